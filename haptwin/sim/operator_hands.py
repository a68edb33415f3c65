"""The simulated person's two hands on the master: who drives them and what they push.

One participant's hands are either the simulated operator's (the autopilot: it plans and
runs the task from what it sees of the slave, ``sim.operator``) or the interactive hand
(it holds the master and follows a target the console sets, ``sim.hand``). Both push on
the links they hold (the handle, the elbow) as a person's hands do: a wrench on the
master's simulated arm, which its link-side torque sensors feel.

The same hands serve the simulation's session (``sim.session.SimSession``, both arms in
one process) and a lab of simulated arms (``sim.lab_arm``: the master's process), so
that the simulated person is one model wherever the arms run. What they see of the
slave is a ``TaskView``: in the session, the slave's world's; in a lab, what the slave's
record brings over the link, with its delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.ipc.refusal import StateRefused
from haptwin.errors import ConfigError
from haptwin.sim.driver import SimulatedFranka
from haptwin.sim.hand import ELBOW_FRAME, Hand, InteractiveHand
from haptwin.sim.normal_blocks import NormalBlocks
from haptwin.sim.operator import SimulatedOperator, Status
from haptwin.sim.participant import Participant, Spread
from haptwin.task.layout import TaskLayout
from haptwin.task.plan import TaskGeometry, TaskView

#: Farthest hand target [m] from the master's base axis.
HAND_REACH_M = 0.85

_Z3, _Z7 = np.zeros(3), np.zeros(7)
_Z3.flags.writeable = _Z7.flags.writeable = False


@dataclass
class Hands:
    """A participant's simulated operator and interactive hand, built ahead of use."""

    participant_seed: int
    geometry: TaskGeometry
    operator: SimulatedOperator
    interactive: InteractiveHand


def build_hands(
    arm: SimulatedFranka,
    layout: TaskLayout,
    world_seed: int,
    participant_seed: int,
    built: int,
    spread: Spread | None = None,
    segment_timeout: float = 25.0,
    session_trial: int = 1,
) -> Hands:
    """The hands of participant ``participant_seed`` (``Participant.draw``) on the master
    ``arm``; ``built``: how many hands this session built before (each new operator draws
    its own trial-to-trial variation)."""
    geometry = TaskGeometry(layout)
    participant = Participant.draw(participant_seed, spread)
    # Both hands draw their tremor from one stream, in tick order, as before blocks.
    rng = NormalBlocks(np.random.default_rng([world_seed, participant_seed, 7]), 3)
    variation = np.random.default_rng([world_seed, participant_seed, 11, built])
    operator = SimulatedOperator(
        participant,
        geometry,
        arm.model,
        arm._world.timestep,
        rng,
        segment_timeout,
        session_trial=session_trial,
        variation=variation,
    )
    interactive = InteractiveHand(Hand(participant, arm.model, arm._world.timestep, rng))
    return Hands(participant_seed, geometry, operator, interactive)


class OperatorHands:
    """The hands holding the master ``arm``: the autopilot or the interactive hand.

    Until coupling engages nobody holds the master (``release``); when it does, the hands
    take hold where the master is (``take_hold``), and each tick they push
    (``step``).
    """

    #: The hands in use (``install``), and their parts: the simulated operator, the
    #: interactive hand, the task's geometry they plan on.
    hands: Hands
    operator: SimulatedOperator
    interactive: InteractiveHand
    geometry: TaskGeometry

    def __init__(self, arm: SimulatedFranka, hands: Hands, autopilot: bool) -> None:
        self.arm = arm
        self.pending_target: np.ndarray | None = None
        self._elbow_wrench = np.zeros(6)
        self.install(hands, autopilot)

    def install(self, hands: Hands, autopilot: bool) -> None:
        """Run from now on with ``hands`` (a new participant's, or the same afresh)."""
        self.hands = hands
        self.operator, self.interactive, self.geometry = (
            hands.operator,
            hands.interactive,
            hands.geometry,
        )
        self.autopilot = autopilot
        hands.interactive.grip(self.arm.read())

    def set_geometry(self, geometry: TaskGeometry) -> None:
        """The task's new geometry (the obstacles moved)."""
        self.geometry = self.hands.geometry = geometry
        self.operator.geometry = geometry

    def release(self) -> None:
        """The hands let go of the master until coupling engages (``take_hold``)."""
        self.arm.clear_wrenches()
        self.pending_target = None

    def take_hold(self, master: ArmState, view: TaskView, t: float) -> None:
        """Coupling engaged: the hands take hold of the master where it is."""
        if self.autopilot:
            self.operator.start(master, view)
        else:
            self.interactive.grip(master)
            if self.pending_target is not None:
                self.interactive.set_target(self.pending_target, t)
                self.pending_target = None

    def hold_still(self) -> None:
        """Nobody moves the hand's target any more (the process ends): the interactive
        hand holds the master where it is, as a person told to stop does; the autopilot,
        if on, lets go of its task for that hold."""
        self.autopilot = False
        self.pending_target = None
        self.interactive.grip(self.arm.read())

    def set_target(self, target: np.ndarray, coupled: bool, t: float) -> None:
        """The interactive hand's target [m], (3,), master base frame; refused while the
        autopilot drives or outside the master's workspace."""
        if self.autopilot:
            raise StateRefused("the autopilot is driving the master; switch it off first")
        reach = float(np.hypot(target[0], target[1]))
        if reach > HAND_REACH_M or not -0.3 <= target[2] <= 0.9:
            raise ConfigError(
                "hand_target", f"{target.round(3).tolist()} is outside the master's workspace"
            )
        if coupled:
            self.interactive.set_target(target, t)
        else:  # the hand takes hold once the arms are coupled, then moves there
            self.pending_target = target

    def set_autopilot(self, on: bool, view: TaskView, coupled: bool) -> None:
        """The simulated operator drives (``on``) or the interactive hand holds."""
        if on == self.autopilot:
            return
        master = self.arm.read()
        if coupled:
            if on:
                self.operator.start(master, view)
            else:
                self.interactive.grip(master)
        self.autopilot = on  # else the hands take hold at coupling

    def step(
        self, master: ArmState, view: TaskView, coupled: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One tick of the hands on ``master``'s state: the person's torque on the master's
        joints [N·m] (7,), the handle force [N] (3,) and the hand's reference [m] (3,).
        While coupled the hands push on the links they hold (the wrenches act from the
        next world step); otherwise nobody holds the master (zeros, the handle's
        position as the reference)."""
        if not coupled:
            return _Z7, _Z3, master.ee_position
        if self.autopilot:
            hand = self.operator
            tau_h = hand.step(master, view)
        else:
            hand = self.interactive
            tau_h = hand.step(master)
        # τ_h = J_mᵀ w_h + J_elbowᵀ f_elbow is kept as the operator's true torque.
        hands = hand.hand
        self.arm.apply_wrench("ee", hands.wrench)
        self._elbow_wrench[:3] = hands.elbow_force
        self.arm.apply_wrench(ELBOW_FRAME, self._elbow_wrench)
        return tau_h, hand.force, hand.reference

    @property
    def segment(self) -> float:
        """The autopilot's task segment, -1 when the interactive hand holds."""
        return float(self.operator.segment) if self.autopilot else -1.0

    @property
    def gave_up(self) -> bool:
        """The autopilot drives and has given up its task (``operator.reason`` says why)."""
        return self.autopilot and self.operator.status is Status.FAILED
