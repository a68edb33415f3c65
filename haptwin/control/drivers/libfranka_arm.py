"""What the FR3 and Panda drivers share: the connection, the start-up calls and the
conversion of libfranka's state (``fr3.Fr3Driver`` through pylibfranka,
``panda.PandaDriver`` through panda-python; both are libfranka underneath).

Each driver gives how it opens the robot (``_open``), loads the robot's model
(``_load_model``) and names its library (``_library``); torque control itself differs
(libfranka's ``readOnce``/``writeOnce`` against its callback loop) and stays in each.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.drivers.coriolis import CoriolisFeed
from haptwin.control.drivers.errors import DriverError, connect_message
from haptwin.control.drivers.libfranka_state import to_arm_state
from haptwin.control.drivers.load import flange_load
from haptwin.control.drivers.load_check import load_mismatch, mismatch_message
from haptwin.control.drivers.realtime_mode import announce, connect_hint, require_fifo
from haptwin.control.drivers.robot_gravity import ReportedGravity, choose_gravity
from haptwin.control.lab_config import CollisionConfig
from haptwin.control.model import ArmModel
from haptwin.control.payload import Payload


def words(exc: BaseException) -> str:
    """libfranka's own text of ``exc`` (its type's name when it has none)."""
    return str(exc) or type(exc).__name__


class LibfrankaArm:
    """One Franka arm through a libfranka binding: the parts of ``ArmDriver`` and of the
    lab's start-up calls that do not depend on how torque control runs.

    Args:
        name: ``"master"`` or ``"slave"``.
        address: the robot's FCI address.
        model: our model of the arm (end-effector pose, Jacobian, fallback gravity).
        allow_no_rt: connect with libfranka's ``kIgnore`` (``drivers.realtime_mode``).
    """

    #: ``"fr3"`` or ``"panda"`` (``limits.JOINT_POSITION_LIMITS``).
    robot_type = ""
    #: The robot's name in messages.
    robot_label = ""
    #: Its states' ``tau_J_d`` is the command the robot last received.
    echoes_commands = True

    def _open(self, address: str, realtime_config: Any) -> None:
        """Connect to the robot at ``address`` (sets ``_robot``); may raise anything."""
        raise NotImplementedError

    def _load_model(self) -> Any:
        """The robot's own model (gravity, Coriolis) of the connected robot."""
        raise NotImplementedError

    def _library(self) -> str:
        """The binding and its version, for ``info``."""
        raise NotImplementedError

    def _connect(self, name: str, address: str, model: ArmModel, allow_no_rt: bool) -> None:
        """The state every driver keeps, then the connection (``DriverError`` with the
        library's words and a hint when the robot refuses it)."""
        self.name = name
        self.address = address
        self.model = ReportedGravity(model)
        #: The robot's own clock [s] at the last state read.
        self.robot_time = 0.0
        #: Robot time [s] between the last two states read.
        self.elapsed = 0.0
        self._robot: Any = None
        self._robot_model: Any = None
        self._last_state: Any = None
        self._armed = False
        self._control_error = ""
        #: The torque sensor's offset at rest [N·m], (7,), removed from every τ_J
        #: (``startup.measure_at_rest``, set by the arm process before control starts).
        self.tau_offset = np.zeros(7)
        #: Adds the robot model's Coriolis torque to each command (once its model is loaded).
        self.coriolis = CoriolisFeed()
        rt = self._lib.RealtimeConfig
        try:
            self._open(address, rt.kIgnore if allow_no_rt else rt.kEnforce)
        except Exception as exc:  # the bindings raise several unrelated types
            message = connect_message(name, self.robot_type, address, exc)
            raise DriverError(message + connect_hint(str(exc))) from exc
        self._realtime = announce(name, allow_no_rt)
        self.allow_no_rt = allow_no_rt

    # -- start-up --------------------------------------------------------------------

    def info(self) -> dict[str, Any]:
        """What the driver knows of the robot and the library (for the console and logs)."""
        return {
            "robot": self.robot_type,
            "address": self.address,
            "library": self._library(),
            "gravity": "robot" if self.model.use_robot else "haptwin",
            "coriolis": "robot" if self._has_coriolis else "none",
            "realtime": self._realtime,
        }

    def first_state(self) -> ArmState:
        """One state outside torque control (``read_once``)."""
        return self._convert(self._robot.read_once())

    def configure(
        self, collision: CollisionConfig, payload: Payload | None, gravity: str = "check"
    ) -> float:
        """Collision thresholds and payload to the robot; load its model and decide whose
        gravity to use (``gravity``: the lab file's ``ArmSpec.gravity``). Returns max
        |g_robot − g_ours| [N·m] at the current pose.

        Raises ``DriverError`` naming what differs when the robot's end effector or load
        (``m_ee``, ``F_x_Cee``, ``m_load``) is not haptwin's model's (``load_check``), or
        the joint whose gravity disagrees (``robot_gravity.choose_gravity``)."""
        try:
            self._robot.set_collision_behavior(
                list(collision.torque_lower),
                list(collision.torque_upper),
                list(collision.force_lower),
                list(collision.force_upper),
            )
            if payload is not None:
                self._robot.set_load(*flange_load(payload))
            self._robot_model = self._load_model()
            state = self._robot.read_once()
        except Exception as exc:
            raise DriverError(
                f"{self.name}: the {self.robot_label} at {self.address} refused set-up: {exc}"
            ) from exc
        found = load_mismatch(state, payload.mass if payload is not None else 0.0)
        if found:
            raise DriverError(mismatch_message(self.name, found))
        robot_g = np.array(self._robot_model.gravity(state), dtype=float)
        ours = self.model._model.gravity(np.array(state.q, dtype=float))
        self.model.use_robot = choose_gravity(self.name, gravity, robot_g, ours)
        return float(np.max(np.abs(robot_g - ours)))

    def _arm(self) -> None:
        """Torque control begins at the next ``read()``: ``DriverError`` under enforced
        real time in a process not at ``SCHED_FIFO`` (``realtime_mode.require_fifo``)."""
        require_fifo(self.name, self.allow_no_rt)
        self._control_error = ""
        self._armed = True

    def recover(self) -> None:
        """libfranka's ``automaticErrorRecovery``, then torque control again (from the
        next ``read()``)."""
        self.stop()
        try:
            self._robot.automatic_error_recovery()
        except Exception as exc:
            raise DriverError(f"{self.name}: error recovery failed: {words(exc)}") from exc
        self.start()

    def start(self) -> None:  # each driver's own
        raise NotImplementedError

    def stop(self) -> None:  # each driver's own
        raise NotImplementedError

    # -- helpers -----------------------------------------------------------------------

    @property
    def control_error(self) -> str:
        """Why libfranka's torque control ended, empty while it runs."""
        return self._control_error

    @property
    def _has_coriolis(self) -> bool:
        """The robot's model gives c(q, q̇) and is trusted (its gravity agreed with ours)."""
        model = self._robot_model
        return model is not None and self.model.use_robot and hasattr(model, "coriolis")

    def _arm_state(self, state: Any) -> ArmState:
        """libfranka's ``state`` as haptwin's, with the robot's gravity taken into our
        model when it is trusted and ``tau_J_d`` less the Coriolis torque added."""
        arm = to_arm_state(state, self.model._model, time.monotonic(), self.tau_offset)
        if self.model.use_robot and self._robot_model is not None:
            self.model.update(arm.q, np.array(self._robot_model.gravity(state), dtype=float))
        if self._has_coriolis:  # tau_J_d in haptwin's terms, the Coriolis torque kept
            ours = self.coriolis.observe(self._robot_model.coriolis(state), arm.tau_J_d)
            arm = replace(arm, tau_J_d=ours)
        return arm

    def _convert(self, state: Any) -> ArmState:  # each driver's own
        raise NotImplementedError
