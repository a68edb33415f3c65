"""Console commands as the master arm's process applies them (between ticks).

Condition, channel weights, fixture and obstacles act on the master side, as in
simulation. E-stop and reset reach both arms through the lab link's words (the
supervisor writes them itself, so they work even when this process is gone); the arm
process tells the trial of them (``estopped``, ``reset``).

Trials run on the same state machine as in simulation (``task.trial``), stepped each
tick (``step_trial``) from the slave's measured joint angles as the lab link brings them:
the peg tip is the end effector of the slave's ``ArmModel``; a simulated slave's record
also brings its puck (``arm_record.read_task``). ``StartTrial`` arms the trial once
the arms are coupled, at the current pose on real arms; simulated arms are first placed
at the neutral pose (``place``), as the simulation places its own. On a simulated master
(``person``, ``sim.lab_arm.SimulatedLabArm``) its participant seed and autopilot flag
choose the simulated person who holds the master, and the hand target and the autopilot
drive that person's hands, as in the simulation; on a real master a person holds it,
and those commands are refused with a reason. While a stop is latched on either arm, a
command that could move an arm (a trial's start included) is refused with
``StopLatched`` first (the console's 409).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from haptwin.control.arm.design_commands import apply_design
from haptwin.control.arm.latched import latched_faults, moves_an_arm, refuse_while_latched
from haptwin.control.arm.master_side import MasterSide
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import ERROR_BITS, FAULT_BITS, TrialState, unbits
from haptwin.control.ipc.refusal import CommandRefused, StateRefused
from haptwin.control.link.passivity import check_torque_delay
from haptwin.control.model import ArmModel
from haptwin.task.layout import TaskLayout
from haptwin.task.layout_edit import edited_layout
from haptwin.task.plan import TaskView
from haptwin.task.trial import Trial


class LabCommands:
    """Applies console commands to the master side; keeps the obstacle layout and the trial.

    Args:
        master: the master arm's side.
        layout: the task's layout at start (slave base frame).
        peer_faults: the fault names the slave's latest record carries (none if omitted).
        slave_model: our model of the slave, its end effector at the peg tip; without it
            no trial can be started.
        coupled: whether the arms are coupled (the trial's start waits for it); always
            if omitted.
        link_delay_s: the link's longest expected one-way delay [s] (``[link]
            max_delay_ms``; 0 over shared memory): joint torque coupling over a slower
            link than ``passivity.TORQUE_DELAY_LIMIT_S`` needs passivity.
        person: the simulated person on a simulated master (``SimulatedLabArm``: its
            ``hands``, ``set_autopilot``, ``set_hand_target``, ``new_participant``);
            ``None`` on a real master.
        place: on simulated arms, places both at the neutral pose at a trial's start
            (the master at once, the slave as it follows the master's record) and
            returns the placement's count; ``None``: a trial starts where the arms stand.
        relink: sets the link emulated over the shared memory (``cmd.SetLink``).
        outage: starts the link outage drill (``cmd.LinkOutage``) on both ends.
    """

    def __init__(
        self,
        master: MasterSide,
        layout: TaskLayout,
        peer_faults: Callable[[], list[str]] | None = None,
        slave_model: ArmModel | None = None,
        coupled: Callable[[], bool] | None = None,
        link_delay_s: float = 0.0,
        person: Any = None,
        place: Callable[[], int] | None = None,
        relink: Callable[[cmd.SetLink], dict] | None = None,
        outage: Callable[[float], dict] | None = None,
    ) -> None:
        self.master = master
        self.person = person
        self.place = place
        #: Sets the link emulated over the shared memory (``runtime.link_setting``);
        #: ``None`` over the network link, whose delay is the network's.
        self.relink = relink
        #: Starts the link outage drill on both ends (``LinkSetting.drill``); ``None``:
        #: refused.
        self.outage = outage
        #: The placement a trial's start made (``place``), until the slave's record
        #: shows it followed: the trial is not stepped on the slave's pose before it.
        self._placed: int | None = None
        self.link_delay_s = link_delay_s
        self.layout = layout
        self.layout_version = 0
        self.peer_faults = peer_faults or list
        self.slave_model = slave_model
        self.coupled = coupled or (lambda: True)
        #: The trial state machine, on the slave's measured peg tip.
        self.trial = Trial.for_layout(layout)
        #: The time [s] of the last ``step_trial`` (the master's state's clock).
        self.now = 0.0
        #: The slave's peg tip [m], (3,), slave base frame, as of the last ``step_trial``.
        self.peg_tip = np.full(3, np.nan)

    @property
    def latched(self) -> list[str]:
        """The faults latched on either arm (master's first)."""
        return latched_faults(self.master.safety.faults, self.peer_faults())[0]

    def apply(self, command: object) -> dict:
        """Apply one command; ``HaptwinError`` (and no change) when refused."""
        if apply_design(self.master, command, self.link_delay_s):
            return {}
        match command:
            case cmd.AddObstacle() | cmd.MoveObstacle() | cmd.RemoveObstacle():
                layout = edited_layout(self.layout, command)
                self.master.set_obstacles(layout.obstacle_centres())
                self.layout = layout
                self.trial.set_layout(layout)
                if self.person is not None:  # the simulated person plans around them
                    self.person.set_layout(layout)
                self.layout_version += 1
                return {"layout_version": self.layout_version}
            case cmd.GetTrial():
                return self.trial.status(self.latched)
            case cmd.StartTrial(max_time_s=limit, max_armed_s=armed):
                refuse_while_latched(self.master.safety.faults, self.peer_faults())
                self.trial.refuse_while_live()
                if self.slave_model is None:
                    raise CommandRefused("no model of the slave: its peg tip is unknown")
                if not self.coupled():
                    raise StateRefused("the arms are not coupled yet; wait for coupling")
                if not np.all(np.isfinite(self.peg_tip)):
                    raise StateRefused("no record from the slave yet: its peg is unknown")
                autopilot = self.person is not None and bool(command.autopilot)
                if self.place is not None:
                    self._placed = self.place()
                if self.person is not None:
                    self.person.new_participant(command.participant_seed, autopilot)
                trial_id = self.trial.arm(self.now, limit, armed, command.trial_id)
                return {"trial_id": trial_id, "autopilot": autopilot}
            case cmd.StopTrial(reason=reason):
                self.trial.stop(self.now, reason)
            case cmd.SetHandTarget() | cmd.SetAutopilot():
                if moves_an_arm(command):
                    refuse_while_latched(self.master.safety.faults, self.peer_faults())
                if self.person is not None:
                    if isinstance(command, cmd.SetAutopilot):
                        self.person.set_autopilot(bool(command.on))
                    else:
                        self.person.set_hand_target(np.array([command.x, command.y, command.z]))
                    return {}
                raise CommandRefused(
                    f"{type(command).__name__} drives the simulated operator, which real "
                    "arms do not have"
                )
            case cmd.SetLink(delay_ms=delay_ms, passivity=passivity):
                if self.relink is None:
                    raise CommandRefused(
                        "over the network link the delay, jitter and loss are the "
                        "network's; the lab file's [link] max_delay_ms and passivity set "
                        "what the arms expect of it"
                    )
                self.trial.refuse_while_live()
                check_torque_delay(self.master.condition, delay_ms / 1000.0, passivity)
                data = self.relink(command)
                self.link_delay_s = delay_ms / 1000.0
                return data
            case cmd.LinkOutage(seconds=seconds):
                if self.outage is None:
                    raise CommandRefused("this arm process runs no link outage drill")
                return self.outage(seconds)
            case _:
                raise CommandRefused(f"unknown command {type(command).__name__}")
        return {}

    # -- the trial, per tick and on the link's words -------------------------------------

    def step_trial(
        self,
        t: float,
        master_faults: Sequence[str],
        slave_q: np.ndarray | None,
        slave_fault_bits: float = 0.0,
        slave_error_bits: float = 0.0,
        task: TaskView | None = None,
        slave_placed: int = 0,
    ) -> TrialState:
        """One tick of the trial at time ``t`` [s].

        Args:
            master_faults: the master's latched faults and robot errors (names).
            slave_q: the slave's measured joint angles [rad], (7,), from its latest
                record; None before its first (the trial then waits, and the arm loop's
                watch ends it if the slave stays silent).
            slave_fault_bits, slave_error_bits: ``FAULT_BITS`` and ``ERROR_BITS`` masks of
                the slave's record.
            task: the task a simulated slave's record shows (its puck), else ``None``.
            slave_placed: the placements the slave's record says it followed.
        The simulated person giving up aborts a running trial with its reason.
        """
        self.now = float(t)
        if slave_q is None or self.slave_model is None:
            return self.trial.state
        if self._placed is not None:
            if slave_placed < self._placed:  # the slave has not placed itself yet
                return self.trial.state
            self._placed = None
        self.peg_tip = self.slave_model.ee_pose(slave_q)[0]
        slave: Sequence[str] = ()
        if slave_fault_bits or slave_error_bits:
            slave = unbits(slave_fault_bits, FAULT_BITS) + unbits(slave_error_bits, ERROR_BITS)
        trial = self.trial
        running = trial.state is TrialState.RUNNING
        puck = bottom = None
        if task is not None:
            puck, bottom = task.puck, task.puck_bottom
        state = trial.step(self.now, self.peg_tip, master_faults, slave, puck, bottom)
        hands = None if self.person is None else self.person.hands
        if running and state is TrialState.RUNNING and hands is not None and hands.gave_up:
            trial.abort(self.now, hands.operator.reason)
        return trial.state

    def estopped(self) -> None:
        """The console's e-stop reached this arm: a live trial ends ("e-stop")."""
        self.trial.abort(self.now, "e-stop")

    def reset(self) -> None:
        """The console's reset reached this arm: a live trial ends ("reset") so that its
        end is seen and recorded; an ended one goes idle."""
        if not self.trial.abort(self.now, "reset"):
            self.trial.clear()
