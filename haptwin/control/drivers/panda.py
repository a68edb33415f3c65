"""A Franka Emika Robot (Panda, system 4.x) under joint torque control, through panda-python.

panda-python bundles libfranka 0.9.2, the last release for system 4.x, which has no
``readOnce``/``writeOnce``: its 1 kHz torque loop runs in C++ (``AppliedTorque``
controller, no damping, no filter) and forwards the latest torque we set. This driver
paces the arm's process itself at 1 kHz (``control.pacing``), reads the latest state the
loop received and sets the next torque. A reflex stops panda-python's controller; the
driver reports the robot's mode and errors and restarts the controller only in
``recover()``.

Not tested against a robot or a simulator here: franky-sim speaks libfranka's newer
protocol, which libfranka 0.9.2 refuses (see README, "Real arms").
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from haptwin.control.arm_state import ArmState
from haptwin.control.drivers.errors import DriverError, connect_message
from haptwin.control.drivers.libfranka_state import to_arm_state
from haptwin.control.drivers.load import flange_load
from haptwin.control.drivers.robot_gravity import ReportedGravity, gravity_agrees
from haptwin.control.lab_config import CollisionConfig
from haptwin.control.model import ArmModel
from haptwin.control.pacing import Pacer
from haptwin.control.payload import Payload


class PandaDriver:
    """One Panda; implements ``control.drivers.ArmDriver`` plus the lab's start-up calls.

    Args:
        name: ``"master"`` or ``"slave"``.
        address: the robot's FCI address.
        model: our model of the arm.
    """

    robot_type = "panda"

    def __init__(self, name: str, address: str, model: ArmModel) -> None:
        try:
            import panda_py
            import panda_py.controllers
        except ImportError as exc:
            raise DriverError(
                f"{name}: the Panda driver needs panda-python: pip install -e '.[panda]'"
            ) from exc
        self._py = panda_py
        self.name = name
        self.address = address
        self.model = ReportedGravity(model)
        #: The robot's own clock [s] at the last state read.
        self.robot_time = 0.0
        self._controller: Any = None
        self._robot_model: Any = None
        self._pacer = Pacer(0.001, live=True, spin=0.0003)
        try:
            self._panda = panda_py.Panda(address)
        except Exception as exc:
            raise DriverError(connect_message(name, "panda", address, exc)) from exc

    def info(self) -> dict[str, Any]:
        """What the driver knows of the robot and the library."""
        return {
            "robot": self.robot_type,
            "address": self.address,
            "library": f"panda-python {getattr(self._py, '__version__', '?')} (libfranka 0.9.2)",
            "gravity": "robot" if self.model.use_robot else "haptwin",
        }

    def first_state(self) -> ArmState:
        """One state outside torque control."""
        return self._convert(self._panda.get_robot().read_once())

    def configure(self, collision: CollisionConfig, payload: Payload | None) -> float:
        """Collision thresholds, payload and gravity source, as ``Fr3Driver.configure``."""
        robot = self._panda.get_robot()
        try:
            robot.set_collision_behavior(
                list(collision.torque_lower),
                list(collision.torque_upper),
                list(collision.force_lower),
                list(collision.force_upper),
            )
            if payload is not None:
                robot.set_load(*flange_load(payload))
            self._robot_model = self._panda.get_model()
            state = robot.read_once()
        except Exception as exc:
            raise DriverError(
                f"{self.name}: the Panda at {self.address} refused set-up: {exc}"
            ) from exc
        robot_g = np.array(self._robot_model.gravity(state), dtype=float)
        ours = self.model._model.gravity(np.array(state.q, dtype=float))
        plausible, diff = gravity_agrees(robot_g, ours)
        self.model.use_robot = plausible
        return diff

    def start(self) -> None:
        """Start panda-python's torque pass-through controller."""
        ctrl = self._py.controllers.AppliedTorque(damping=np.zeros(7), filter_coeff=1.0)
        try:
            self._panda.start_controller(ctrl)
        except Exception as exc:
            raise DriverError(f"{self.name}: torque control did not start: {exc}") from exc
        self._controller = ctrl

    def stop(self) -> None:
        """Stop the controller."""
        self._controller = None
        try:
            self._panda.stop_controller()
        except Exception:  # already stopped
            pass

    def read(self) -> ArmState:
        """The latest state, at this process's own 1 kHz tick."""
        self._pacer.wait()
        return self._convert(self._panda.get_state())

    def write(self, tau: np.ndarray) -> None:
        """The torque [N·m], (7,), gravity excluded, that the C++ loop sends from now on."""
        if self._controller is not None:
            self._controller.set_control(np.asarray(tau, dtype=float))

    def recover(self) -> None:
        """libfranka's ``automaticErrorRecovery``, then the controller again."""
        self._controller = None
        try:
            self._panda.recover()
        except Exception as exc:
            raise DriverError(f"{self.name}: error recovery failed: {exc}") from exc
        self.start()

    def _convert(self, state: Any) -> ArmState:
        self.robot_time = state.time.to_sec()
        arm = to_arm_state(state, self.model._model, time.monotonic())
        if self.model.use_robot and self._robot_model is not None:
            self.model.update(arm.q, np.array(self._robot_model.gravity(state), dtype=float))
        return arm
