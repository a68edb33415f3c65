"""A stand-in for pylibfranka (libfranka ≥ 0.16) with the behaviour the FR3 driver meets.

Kept from libfranka: ``RobotMode`` values named ``Move``, ``Idle``, …;
``Robot(address, RealtimeConfig)`` refuses ``kEnforce`` on a kernel without real-time
support; ``start_torque_control()`` returns an active control whose ``readOnce`` gives
``(state, Duration)`` and whose ``writeOnce`` sends ``Torques``; a command with
``motion_finished`` ends the motion; a reflex ends it with an exception from
``readOnce``, after which the control object is dead; an active control dropped without
``motion_finished`` sends a StopMove from its destructor (counted here: in libfranka a
StopMove answered "aborted" throws from the destructor and terminates the process).
The robot reports the last command it received as ``tau_J_d``.
"""

from __future__ import annotations

import enum
import sys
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
    pass


class Scripted:
    """The robot behind every fake ``Robot`` (tests set its fields)."""

    realtime_kernel = True
    ms = 0
    mode = RobotMode.Idle
    errors = Errors()
    tau_J_d = [0.0] * 7
    #: Joint velocities [rad/s] of every state.
    dq = [0.0] * 7
    #: Standard deviation [N·m] of the torque sensor's white noise on tau_J (seeded).
    noise_std = 0.0
    rng = np.random.default_rng(0)
    #: A reflex at this many ``readOnce`` calls into the next control (None: never).
    reflex_after: int | None = None
    #: Every Torques the robot received, in order.
    received: list = []
    stop_moves_from_destructor = 0
    controls_started = 0
    recoveries = 0
    realtime_config = None

    @classmethod
    def reset(cls) -> None:
        cls.realtime_kernel = True
        cls.ms, cls.mode, cls.errors = 0, RobotMode.Idle, Errors()
        cls.tau_J_d = [0.0] * 7
        cls.dq = [0.0] * 7
        cls.noise_std, cls.rng = 0.0, np.random.default_rng(0)
        cls.reflex_after = None
        cls.received = []
        cls.stop_moves_from_destructor = cls.controls_started = cls.recoveries = 0
        cls.realtime_config = None

    @classmethod
    def state(cls) -> RobotState:
        cls.ms += 1
        return RobotState(
            q=[0.001 * cls.ms] * 7,
            dq=list(cls.dq),
            tau_J=(cls.noise_std * cls.rng.standard_normal(7)).tolist(),
            tau_J_d=list(cls.tau_J_d),
            robot_mode=cls.mode,
            current_errors=cls.errors,
            control_command_success_rate=1.0,
            time=Duration(cls.ms),
        )


class ActiveControl:
    def __init__(self) -> None:
        self.active = True
        self.reads = 0

    def readOnce(self):
        if not self.active:
            raise ControlException("libfranka: no active motion")
        self.reads += 1
        if Scripted.reflex_after is not None and self.reads > Scripted.reflex_after:
            Scripted.reflex_after = None
            self.active = False
            Scripted.mode, Scripted.errors = RobotMode.Reflex, Errors(joint_reflex=True)
            raise ControlException("libfranka: Move command aborted: motion aborted by reflex!")
        return Scripted.state(), Duration(1)

    def writeOnce(self, torques: Torques) -> None:
        if not self.active:
            raise ControlException("libfranka: no active motion")
        Scripted.received.append(torques)
        Scripted.tau_J_d = list(torques.tau_J)
        if torques.motion_finished:
            self.active = False
            Scripted.mode = RobotMode.Idle

    def __del__(self) -> None:
        if self.active:
            Scripted.stop_moves_from_destructor += 1


class Model:
    """libfranka's ``Model``: gravity zero, and a Coriolis torque easy to compute by hand,
    c_j = 2 q̇_j² [N·m]."""

    def coriolis(self, state: RobotState) -> list:
        return [2.0 * v * v for v in state.dq]

    def gravity(self, state: RobotState) -> list:
        return [0.0] * 7


class Robot:
    def __init__(self, address: str, realtime_config: RealtimeConfig) -> None:
        Scripted.realtime_config = realtime_config
        if realtime_config is RealtimeConfig.kEnforce and not Scripted.realtime_kernel:
            raise RuntimeError("libfranka: Running kernel does not have realtime capabilities.")

    def read_once(self) -> RobotState:
        return Scripted.state()

    def start_torque_control(self) -> ActiveControl:
        if Scripted.errors or Scripted.mode is not RobotMode.Idle:
            raise ControlException("libfranka: command rejected in the current mode")
        Scripted.controls_started += 1
        Scripted.mode = RobotMode.Move
        return ActiveControl()

    def load_model(self) -> Model:
        return Model()

    def automatic_error_recovery(self) -> None:
        Scripted.recoveries += 1
        Scripted.mode, Scripted.errors = RobotMode.Idle, Errors()

    def stop(self) -> None:
        pass


def install(monkeypatch) -> types.ModuleType:
    """Make ``import pylibfranka`` give this fake, with a fresh scripted robot."""
    Scripted.reset()
    module = types.ModuleType("pylibfranka")
    for obj in (RobotMode, RealtimeConfig, Torques, RobotState, Robot):
        setattr(module, obj.__name__, obj)
    module.__version__ = "0.21.3-fake"
    monkeypatch.setitem(sys.modules, "pylibfranka", module)
    return module
