"""A stand-in for pylibfranka (libfranka ≥ 0.16) with the behaviour the FR3 driver meets.

Kept from libfranka: ``RobotMode`` values named ``Move``, ``Idle``, …;
``Robot(address, RealtimeConfig)`` refuses ``kEnforce`` on a kernel without real-time
support; ``start_torque_control()`` returns an active control whose ``readOnce`` gives
``(state, Duration)`` and whose ``writeOnce`` sends ``Torques``; a command with
``motion_finished`` ends the motion; a reflex aborts it, and from then on ``readOnce``
raises libfranka's ``ControlException`` (``throwOnMotionError``) while the control stays
unfinished. As in libfranka's ``active_control.cpp``: ``writeOnce`` with
``motion_finished`` marks the control finished *before* it asks the robot to finish the
motion, which raises for an aborted one; a control dropped unfinished runs
``cancelMotion`` from its destructor: a StopMove, counted here, which for an aborted
motion throws inside the destructor, and C++ then terminates the process
(``Scripted.terminations``; with ``abort_on_terminate`` the fake aborts the process as
``std::terminate`` does). An active control holds the robot's control lock until it
finished cleanly or is destroyed: ``start_torque_control`` and
``automatic_error_recovery`` raise ``InvalidOperationException`` meanwhile. The robot
reports the last command it received as ``tau_J_d``.
"""

from __future__ import annotations

import enum
import os
import sys
import time
import types
from dataclasses import dataclass

import numpy as np

from tests.control.fake_panda_py import Duration, Errors


class RobotMode(enum.Enum):
    Other = 0
    Idle = 1
    Move = 2
    Guiding = 3
    Reflex = 4
    UserStopped = 5
    AutomaticErrorRecovery = 6


class RealtimeConfig(enum.Enum):
    kEnforce = 0
    kIgnore = 1


class Torques:
    def __init__(self, torques: list) -> None:
        self.tau_J = list(torques)
        self.motion_finished = False


@dataclass
class RobotState:
    q: list
    dq: list
    tau_J: list
    tau_J_d: list
    robot_mode: RobotMode
    current_errors: Errors
    control_command_success_rate: float
    time: Duration


class ControlException(RuntimeError):
    """libfranka's ``ControlException`` (pylibfranka: a ``RuntimeError``)."""


class NetworkException(RuntimeError):
    """libfranka's ``NetworkException``."""


class InvalidOperationException(RuntimeError):
    """libfranka's ``InvalidOperationException``."""


#: libfranka's words for a motion a reflex aborted.
REFLEX_TEXT = 'libfranka: Move command aborted: motion aborted by reflex! ["joint_reflex"]'


class Scripted:
    """The robot behind every fake ``Robot`` (tests set its fields)."""

    realtime_kernel = True
    ms = 0
    mode = RobotMode.Idle
    errors = Errors()
    tau_J_d = [0.0] * 7
    #: Joint velocities [rad/s] of every state.
    dq = [0.0] * 7
    #: Joint angles [rad] of every state; None: 1 mrad per ms on every joint.
    q: list | None = None
    #: Robot time [s] a read waits for its state (0: the fake answers at once).
    period_s = 0.0
    #: The robot model's g(q) [N·m] as a function of q; None: all zeros, as franky-sim's.
    gravity = None
    #: The torque sensor's offset [N·m], (7,), on every tau_J.
    tau_bias = [0.0] * 7
    #: Standard deviation [N·m] of the torque sensor's white noise on tau_J (seeded).
    noise_std = 0.0
    rng = np.random.default_rng(0)
    #: A reflex at this many ``readOnce`` calls into the next control (None: never).
    reflex_after: int | None = None
    #: The Franka Hand: width [m], is_grasped, or a function giving both (None: those).
    hand_width, hand_grasped, hand_state = 0.02, True, None
    #: Every Torques the robot received, in order.
    received: list = []
    stop_moves_from_destructor = 0
    #: Exceptions thrown inside a destructor (C++ ``std::terminate``: the process dies).
    terminations = 0
    #: Abort the process on such a throw, as C++ does (for tests in a subprocess).
    abort_on_terminate = False
    #: Active controls holding the robot's control lock.
    locked = 0
    controls_started = 0
    recoveries = 0
    realtime_config = None

    @classmethod
    def reset(cls) -> None:
        cls.realtime_kernel = True
        cls.ms, cls.mode, cls.errors = 0, RobotMode.Idle, Errors()
        cls.tau_J_d = [0.0] * 7
        cls.dq = [0.0] * 7
        cls.q, cls.period_s, cls.gravity = None, 0.0, None
        cls.hand_width, cls.hand_grasped, cls.hand_state = 0.02, True, None
        cls.noise_std, cls.rng = 0.0, np.random.default_rng(0)
        cls.tau_bias = [0.0] * 7
        cls.reflex_after = None
        cls.received = []
        cls.stop_moves_from_destructor = cls.controls_started = cls.recoveries = 0
        cls.terminations = cls.locked = 0
        cls.abort_on_terminate = False
        cls.realtime_config = None

    @classmethod
    def state(cls) -> RobotState:
        cls.ms += 1
        return RobotState(
            q=[0.001 * cls.ms] * 7 if cls.q is None else list(cls.q),
            dq=list(cls.dq),
            tau_J=(np.array(cls.tau_bias) + cls.noise_std * cls.rng.standard_normal(7)).tolist(),
            tau_J_d=list(cls.tau_J_d),
            robot_mode=cls.mode,
            current_errors=cls.errors,
            control_command_success_rate=1.0,
            time=Duration(cls.ms),
        )


class ActiveControl:
    def __init__(self) -> None:
        self.finished = False
        self.aborted = False
        self.holds_lock = True
        Scripted.locked += 1
        self.reads = 0

    def _unlock(self) -> None:
        if self.holds_lock:
            self.holds_lock = False
            Scripted.locked -= 1

    def readOnce(self):
        if self.aborted:  # throwOnMotionError, at every read after the abort
            raise ControlException(REFLEX_TEXT)
        self.reads += 1
        if Scripted.period_s:
            time.sleep(Scripted.period_s)
        if Scripted.reflex_after is not None and self.reads > Scripted.reflex_after:
            Scripted.reflex_after = None
            self.aborted = True
            Scripted.mode, Scripted.errors = RobotMode.Reflex, Errors(joint_reflex=True)
            raise ControlException(REFLEX_TEXT)
        return Scripted.state(), Duration(1)

    def writeOnce(self, torques: Torques) -> None:
        if self.finished:
            raise ControlException("writeOnce must not be called after the motion has finished.")
        if torques.motion_finished:
            self.finished = True  # before finishMotion, as libfranka sets it
            if self.aborted:  # the robot answers the finish "aborted"; the lock stays held
                raise ControlException(REFLEX_TEXT)
            Scripted.received.append(torques)
            Scripted.tau_J_d = list(torques.tau_J)
            Scripted.mode = RobotMode.Idle
            self._unlock()
            return
        if not self.aborted:  # sent by UDP; an aborted motion's robot ignores it
            Scripted.received.append(torques)
            Scripted.tau_J_d = list(torques.tau_J)

    def __del__(self) -> None:
        self._unlock()
        if self.finished:
            return
        Scripted.stop_moves_from_destructor += 1  # cancelMotion: a StopMove
        if self.aborted:  # answered "aborted": a throw inside a destructor
            Scripted.terminations += 1
            if Scripted.abort_on_terminate:
                os.write(2, b"terminate called after throwing an instance of ControlException\n")
                os.abort()
        else:
            Scripted.mode = RobotMode.Idle


class Model:
    """libfranka's ``Model``: gravity zero, and a Coriolis torque easy to compute by hand,
    c_j = 2 q̇_j² [N·m]."""

    def coriolis(self, state: RobotState) -> list:
        return [2.0 * v * v for v in state.dq]

    def gravity(self, state: RobotState) -> list:
        if Scripted.gravity is not None:
            return list(Scripted.gravity(np.array(state.q, dtype=float)))
        return [0.0] * 7


class Robot:
    def __init__(self, address: str, realtime_config: RealtimeConfig) -> None:
        Scripted.realtime_config = realtime_config
        if realtime_config is RealtimeConfig.kEnforce and not Scripted.realtime_kernel:
            raise RuntimeError("libfranka: Running kernel does not have realtime capabilities.")

    def read_once(self) -> RobotState:
        return Scripted.state()

    def start_torque_control(self) -> ActiveControl:
        if Scripted.locked:
            raise InvalidOperationException(
                "libfranka: Tried to start a control loop while another one is running"
            )
        if Scripted.errors or Scripted.mode is not RobotMode.Idle:
            raise ControlException("libfranka: command rejected in the current mode")
        Scripted.controls_started += 1
        Scripted.mode = RobotMode.Move
        return ActiveControl()

    def set_collision_behavior(self, *thresholds) -> None:
        pass

    def set_load(self, mass, com, inertia) -> None:
        pass

    def load_model(self) -> Model:
        return Model()

    def automatic_error_recovery(self) -> None:
        if Scripted.locked:
            raise InvalidOperationException(
                "libfranka: Tried to start a control loop while another one is running"
            )
        Scripted.recoveries += 1
        Scripted.mode, Scripted.errors = RobotMode.Idle, Errors()

    def stop(self) -> None:
        pass


@dataclass
class GripperState:
    width: float
    is_grasped: bool
    max_width: float = 0.08


class Gripper:
    """libfranka's ``Gripper``: ``read_once`` gives the hand's width and grasp
    (``Scripted.hand_width`` [m], ``Scripted.hand_grasped``, or the function
    ``Scripted.hand_state`` returning both)."""

    def __init__(self, address: str) -> None:
        self.address = address

    def read_once(self) -> GripperState:
        if Scripted.hand_state is not None:
            return GripperState(*Scripted.hand_state())
        return GripperState(Scripted.hand_width, Scripted.hand_grasped)


def install(monkeypatch) -> types.ModuleType:
    """Make ``import pylibfranka`` give this fake, with a fresh scripted robot."""
    Scripted.reset()
    module = types.ModuleType("pylibfranka")
    for obj in (
        RobotMode,
        RealtimeConfig,
        Torques,
        RobotState,
        Robot,
        Gripper,
        GripperState,
        ControlException,
        NetworkException,
        InvalidOperationException,
    ):
        setattr(module, obj.__name__, obj)
    module.__version__ = "0.21.3-fake"
    monkeypatch.setitem(sys.modules, "pylibfranka", module)
    return module
