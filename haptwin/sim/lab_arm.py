"""A simulated Franka for a lab's arm process: ``robot = "sim"`` in a lab file.

ros2_control's idea: simulation is one more hardware under the one arm loop. A lab of
simulated arms runs exactly as a lab of real ones (``runtime.arm_process``: one process
per arm, the record over shared memory or the network, the start-up phases, the
confirmations, the arm watch, the safety stage, passivity at the link's boundary); only
the driver differs.

Each arm's process holds a world of its own arm (``TwinWorld(arms=(role,))``): the
two-arm world less the other arm, so the slave's carries the peg beside the table, the
holes and the puck, and the master's stands on its plinth as far from them as in the
two-arm world. The two arms never touch, so two worlds are exact: the only coupling
between them is the record, as between two real arms.

As libfranka's torque loop does, ``read()`` blocks until the next millisecond of the
wall clock (the robot's 1 kHz clock), steps the world once with the last command
written and returns the new state; the state's ``time`` is ``time.monotonic()``, as the
real drivers' is, and ``robot_time`` the world's. Outside torque control (before
``start()``, after ``stop()``) the robot's own controller holds the arm where it is
(``SimulatedFranka.hold``), as a Franka between two controls does. A reflex holds it with
the error reported until ``recover()``.

The slave's world shows its task: each tick the slave's record carries it
(``observe_world``: peg tip, puck, puck hole bottom, contact force), and each arm's
record its true external torque, as the simulation's row has it. The master's world
holds the simulated person's hands (``hands``, ``sim.operator_hands``): while the
master's loop is coupled they hold the master and push on it, planning from what the
slave's latest record shows of the task, as a person sees the slave's side through
what reaches the master's (with the link's delay, where there is one). They never read
the slave's world.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from haptwin.control.arm.arm_record import read_task, write_task
from haptwin.control.arm.arm_state import ArmState
from haptwin.control.ipc.lab_link import RECORD
from haptwin.control.model import ArmModel
from haptwin.sim.operator_hands import OperatorHands, build_hands
from haptwin.sim.participant import Spread
from haptwin.sim.world import SimConfig, TwinWorld
from haptwin.task.layout import TaskLayout
from haptwin.task.plan import TaskGeometry, TaskView

_Z3, _Z7 = np.zeros(3), np.zeros(7)
_TRUE, _IDEAL = RECORD["tau_ext_true"], RECORD["tau_ext_ideal"]
_Z3.flags.writeable = _Z7.flags.writeable = False


class SimulatedLabArm:
    """One simulated arm behind the lab drivers' interface (``drivers.fr3.Fr3Driver``'s
    start-up calls and ``control.drivers.ArmDriver``).

    Args:
        name: ``"master"`` or ``"slave"``.
        model: our model of the arm (the lab's, ``arm_process.lab_models``).
        sim: the world: its task layout, its seed (each arm's link errors, drawn as in
            the two-arm world) and its sensor.
        pace: blocks until the next tick's deadline (the arm process's
            ``runtime.pacing.Pacer.wait``, ``runtime.arm_process.lab_driver``); ``None``
            returns at once (a test's).
    """

    robot_type = "sim"
    robot_label = "simulated Panda"

    def __init__(
        self,
        name: str,
        model: ArmModel,
        sim: SimConfig,
        pace: Callable[[], object] | None = None,
    ) -> None:
        self.world = TwinWorld(sim, arms=(name,))
        self.arm = self.world.arms[name]
        self.name = name
        self.address = f"sim:{name}"
        self.model = model
        #: The torque sensor's offset at rest [N·m], (7,), removed from every τ_J
        #: (``startup.measure_at_rest``, set by the arm process before control starts).
        self.tau_offset = np.zeros(7)
        #: The world's clock [s] at the last state read, and the time between the last two.
        self.robot_time = 0.0
        self.elapsed = 0.0
        #: Why torque control ended, empty while it runs (never: a simulated arm's
        #: reflexes are reported in its state's errors).
        self.control_error = ""
        self._pace = pace
        self._armed = False
        self.arm.hold()
        self._raw: ArmState = self.arm.read()  # the last state, on the world's clock
        #: The simulated person's hands on the master (``attach_hands``), else ``None``.
        self.hands: OperatorHands | None = None
        self._peer: Callable[[], np.ndarray | None] = lambda: None
        self._holding: Callable[[], bool] = lambda: False
        self._held = False
        self._view: TaskView | None = None
        self._hands_built = 0
        #: The hands' torque on the master's joints [N·m], their handle force [N] and
        #: reference [m] at the last tick (zeros while nobody holds the master).
        self.hand_out: tuple[np.ndarray, np.ndarray, np.ndarray] = (_Z7, _Z3, _Z3)

    # -- start-up --------------------------------------------------------------------

    def info(self) -> dict[str, Any]:
        """What the driver is (for the console and logs)."""
        return {
            "robot": self.robot_type,
            "address": self.address,
            "library": f"mujoco {mujoco.__version__}",
            "gravity": "haptwin",
            "coriolis": "none",
            "realtime": "simulated",
        }

    def first_state(self) -> ArmState:
        """The next state outside torque control (the robot's controller holding the arm)."""
        return self._next()

    def configure(self, collision: Any, payload: Any, gravity: str = "check") -> float:
        """The simulated robot adds g(q) from haptwin's own model: nothing to set, and no
        difference between its gravity and ours (0 N·m). Its collision reflex is its
        joint position and velocity reflexes (``sim.driver``)."""
        return 0.0

    def start(self) -> None:
        """Torque control begins at the next ``read()``."""
        self._armed = True

    def stop(self) -> None:
        """End torque control: the robot's controller holds the arm. Never raises."""
        self._armed = False
        self.arm.hold()

    def recover(self) -> None:
        """Clear the reflex and resume torque control from the next ``read()``."""
        self.arm.recover()
        self._armed = True

    # -- ArmDriver ---------------------------------------------------------------------

    def read(self) -> ArmState:
        """The next state: waits for the next millisecond and steps the world once."""
        if self._armed:
            self._armed = False
            self.arm.recover()  # the brakes open; the command starts from zero
        return self._next()

    def write(self, tau: np.ndarray) -> None:
        """Command joint torques [N·m], (7,), gravity excluded, for the next step; ignored
        while the arm is held (outside torque control or after a reflex). The person's
        hands, if any, push for the same step."""
        self.arm.write(tau)
        if self.hands is not None:
            self._step_hands()

    # -- the task (the slave's world) ----------------------------------------------------

    def observe_world(self, record: np.ndarray) -> None:
        """What only the world knows, into this arm's record: the slave's task as its
        world shows it (``write_task``; a master's world shows none, NaN), and the arm's
        true external torque and a perfect sensor's ``τ_J − g`` (``tau_ext_true``,
        ``tau_ext_ideal``, as the simulation's own row has them)."""
        if "slave" in self.world.arms:
            w = self.world
            write_task(record, w.task_view(), w.slave_contact_force())
        else:
            write_task(record, None)
        record[_TRUE] = self.arm.tau_ext_true
        record[_IDEAL] = self.arm.tau_ext_ideal

    def place_at_neutral(self) -> None:
        """Place the arm at the neutral pose, at rest, the puck at its start (a trial's
        start, as the simulation places its arms): the hands let go until the loops have
        coupled again. The world's clock (the robot's) runs on."""
        now = self.world.data.time
        self.world.reset()
        self.world.data.time = now
        if self.hands is not None and self._held:
            self.hands.release()
        self._held = False
        self.hand_out = (_Z7, _Z3, _Z3)

    def current_state(self) -> ArmState:
        """The arm's state now, without a step (after ``place_at_neutral``)."""
        return self._state(self.arm.read())

    def set_layout(self, layout: TaskLayout) -> None:
        """The task's obstacles as the console last edited them: in this arm's world (the
        slave's keep-out takes them from the master's record, ``ArmLoop``) and in the
        plans of the person's hands, if any."""
        self.world.set_obstacles(layout)
        if self.hands is not None:
            self.hands.set_geometry(TaskGeometry(layout))

    # -- the simulated person (the master's world) -----------------------------------------

    def attach_hands(
        self,
        participant_seed: int,
        autopilot: bool,
        peer: Callable[[], np.ndarray | None],
        holding: Callable[[], bool],
        spread: Spread | None = None,
    ) -> None:
        """The simulated participant ``participant_seed``'s hands on this (master) arm.
        ``peer``: the slave's latest record (what the person sees of its side);
        ``holding``: whether the master's loop is coupled (the hands hold it then)."""
        self._peer, self._holding, self._spread = peer, holding, spread
        self.hands = OperatorHands(self.arm, self._build_hands(participant_seed), autopilot)

    def _build_hands(self, participant_seed: int):
        built, self._hands_built = self._hands_built, self._hands_built + 1
        w = self.world
        return build_hands(self.arm, w.layout, w.config.seed, participant_seed, built, self._spread)

    def new_participant(self, participant_seed: int, autopilot: bool) -> None:
        """A trial's participant takes hold: new hands for ``participant_seed``, driven by
        the simulated operator when ``autopilot`` (it starts at once while coupled)."""
        assert self.hands is not None
        self.hands.install(self._build_hands(participant_seed), False)
        self.set_autopilot(autopilot)

    def set_autopilot(self, on: bool) -> None:
        """The simulated operator drives the master (``on``) or the interactive hand
        holds it; refused (``StateRefused``) with nothing seen of the slave yet."""
        assert self.hands is not None
        view = self._seen()
        if view is None and on and self._held:
            from haptwin.control.ipc.refusal import StateRefused

            raise StateRefused("no record of the slave's task yet: the operator sees nothing")
        self.hands.set_autopilot(on, view, self._held)  # type: ignore[arg-type]

    def set_hand_target(self, target: np.ndarray) -> None:
        """The interactive hand's target [m], (3,), master base frame (``OperatorHands``)."""
        assert self.hands is not None
        self.hands.set_target(target, self._held, self.world.time)

    def _seen(self) -> TaskView | None:
        """What the slave's latest record shows of its task (the last seen, if none)."""
        record = self._peer()
        view = read_task(record) if record is not None else None
        if view is not None:
            self._view = view
        return self._view

    def _step_hands(self) -> None:
        hands = self.hands
        assert hands is not None
        holding = self._holding()
        view = self._seen() if holding else None
        if holding and view is not None:
            if not self._held:
                hands.take_hold(self._raw, view, self.world.time)
                self._held = True
            self.hand_out = hands.step(self._raw, view, True)
        elif self._held:  # coupling ended: the hands let go
            hands.release()
            self._held = False
            self.hand_out = (_Z7, _Z3, self._raw.ee_position)

    def fail(self, error: str = "communication_constraints_violation") -> None:
        """Fail as a robot whose library aborted its torque control (a fault drill)."""
        self.arm.fail(error)

    # -- helpers -----------------------------------------------------------------------

    def _next(self) -> ArmState:
        if self._pace is not None:
            self._pace()
        self.world.step()
        self.elapsed = self.world.time - self.robot_time
        self.robot_time = self.world.time
        return self._state(self.arm.read())

    def _state(self, state: ArmState) -> ArmState:
        """``state`` (the world's) as the lab drivers give it: on the monotonic clock, the
        offset at rest removed."""
        self._raw = state
        return dataclasses.replace(
            state, time=time.monotonic(), tau_J=state.tau_J - self.tau_offset
        )
