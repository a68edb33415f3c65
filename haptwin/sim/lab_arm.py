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
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.model import ArmModel
from haptwin.sim.world import SimConfig, TwinWorld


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
        while the arm is held (outside torque control or after a reflex)."""
        self.arm.write(tau)

    def fail(self, error: str = "communication_constraints_violation") -> None:
        """Fail as a robot whose library aborted its torque control (a fault drill)."""
        self.arm.fail(error)

    # -- helpers -----------------------------------------------------------------------

    def _next(self) -> ArmState:
        if self._pace is not None:
            self._pace()
        self.world.step()
        state = self.arm.read()
        self.elapsed = self.world.time - self.robot_time
        self.robot_time = self.world.time
        return dataclasses.replace(
            state, time=time.monotonic(), tau_J=state.tau_J - self.tau_offset
        )
