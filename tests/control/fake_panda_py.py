"""A stand-in for panda-python ≥ 1.0 that behaves as it does, for the Panda driver's tests.

What it keeps of panda-python and libfranka 0.9.2 (read in their sources): ``RobotMode``
values named ``kMove``, ``kIdle``, …; ``Robot.control(callback, limit_rate=True,
cutoff_frequency=100.0)`` calls ``callback(state, duration)`` once per robot tick and
ends when a returned ``Torques`` has ``motion_finished``, when the callback raises
(the motion is cancelled, the robot goes idle) or on a reflex (mode ``kReflex``,
errors set, an exception out of ``control``); the robot reports the last command it
received as ``tau_J_d``; ``Panda.get_state()`` returns a cached copy that this loop
does not refresh; ``Panda.raise_error()`` re-raises an error of panda-python's own
controller thread. The robot's clock advances 1 ms per state; a silence
(``silent_after``) stops the states for a while, with the GIL held as panda-python's
binding holds it, or released.
"""

from __future__ import annotations

import ctypes
import enum
import sys
import threading
import types
from dataclasses import dataclass, field


class RobotMode(enum.Enum):
    kOther = 0
    kIdle = 1
    kMove = 2
    kGuiding = 3
    kReflex = 4
    kUserStopped = 5
    kAutomaticErrorRecovery = 6


class Errors:
    """libfranka's ``Errors``: one bool per error, truthy when any is set."""

    def __init__(self, **set_: bool) -> None:
        self.joint_reflex = set_.get("joint_reflex", False)
        self.communication_constraints_violation = set_.get(
            "communication_constraints_violation", False
        )

    def __bool__(self) -> bool:
        return self.joint_reflex or self.communication_constraints_violation


class Duration:
    def __init__(self, milliseconds: int = 0) -> None:
        self._ms = milliseconds

    def to_sec(self) -> float:
        return self._ms / 1000.0

    def to_msec(self) -> int:
        return self._ms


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


class Torques:
    def __init__(self, torques: list) -> None:
        if len(torques) != 7:
            raise TypeError("Torques needs 7 values")
        self.tau_J = list(torques)
        self.motion_finished = False


class RealtimeConfig(enum.Enum):
    kEnforce = 0
    kIgnore = 1


class ControlException(RuntimeError):
    """libfranka's ``ControlException`` as panda-python raises it."""


class NetworkException(RuntimeError):
    """libfranka's ``NetworkException``."""


@dataclass
class FakeRobot:
    """libfranka's ``Robot`` with a scripted robot behind it."""

    #: Robot ticks [ms] since the connection.
    ms: int = 0
    mode: RobotMode = RobotMode.kIdle
    errors: Errors = field(default_factory=Errors)
    #: The last torque command the robot received [N·m] (its ``tau_J_d``).
    tau_J_d: list = field(default_factory=lambda: [0.0] * 7)
    #: Every ``Torques`` the callbacks returned, in order.
    received: list = field(default_factory=list)
    #: (limit_rate, cutoff_frequency) of each ``control`` call.
    control_calls: list = field(default_factory=list)
    #: A reflex ends control at this many callbacks into the next ``control`` (None: never).
    reflex_after: int | None = None
    #: Commands the robot does not receive (callback numbers, 1-based, of the next control).
    drop: set = field(default_factory=set)
    #: The link is gone: every call raises ``NetworkException``.
    unplugged: bool = False
    #: After this many callbacks into the next control the robot's states stop arriving
    #: for ``silence_ms`` of robot time (None: never).
    silent_after: int | None = None
    silence_ms: int = 30
    #: During the silence libfranka's thread keeps the GIL, as panda-python's ``control``
    #: binding does while it waits for the robot (else it waits for ``resume``).
    silence_holds_gil: bool = False
    resume: threading.Event = field(default_factory=threading.Event)
    #: Longest control run, so a broken test cannot hang.
    max_ticks: int = 100_000
    recoveries: int = 0

    def _state(self) -> RobotState:
        t = self.ms / 1000.0
        q = [0.1 * t + 0.01 * j for j in range(7)]  # the arm moves: a frozen state shows
        return RobotState(
            q=q,
            dq=[0.1] * 7,
            tau_J=[0.0] * 7,
            tau_J_d=list(self.tau_J_d),
            robot_mode=self.mode,
            current_errors=self.errors,
            control_command_success_rate=1.0,
            time=Duration(self.ms),
        )

    def read_once(self) -> RobotState:
        if self.unplugged:
            raise NetworkException("libfranka: UDP receive: Timeout")
        self.ms += 1
        return self._state()

    def control(self, control_callback, limit_rate: bool = True, cutoff_frequency: float = 100.0):
        self.control_calls.append((limit_rate, cutoff_frequency))
        if self.errors or self.mode is not RobotMode.kIdle:
            raise ControlException(
                "libfranka: Move command rejected: command not possible in the current mode!"
            )
        self.mode = RobotMode.kMove
        for n in range(1, self.max_ticks + 1):
            if self.unplugged:
                self.mode = RobotMode.kIdle
                raise NetworkException("libfranka: UDP receive: Timeout")
            self.ms += 1
            try:
                torques = control_callback(self._state(), Duration(0 if n == 1 else 1))
            except BaseException:
                self.mode = RobotMode.kIdle  # libfranka cancels the motion
                raise
            self.received.append(torques)
            if n == self.silent_after:
                self._silence()
            if n not in self.drop:
                self.tau_J_d = list(torques.tau_J)
            if torques.motion_finished:
                self.mode = RobotMode.kIdle
                return
            if self.reflex_after is not None and n >= self.reflex_after:
                self.reflex_after = None
                self.mode = RobotMode.kReflex
                self.errors = Errors(joint_reflex=True)
                raise ControlException(
                    'libfranka: Move command aborted: motion aborted by reflex! ["joint_reflex"]'
                )
        raise AssertionError("the fake robot's control ran too long")

    def _silence(self) -> None:
        """No state for ``silence_ms`` of robot time: blocking with the GIL held (a C call
        through ``ctypes.PyDLL``, which keeps it) or released (waiting for ``resume``)."""
        if self.silence_holds_gil:
            ctypes.PyDLL(None).usleep(self.silence_ms * 1000)
        else:
            self.resume.wait(10.0)
        self.ms += self.silence_ms

    def set_collision_behavior(self, *limits) -> None:
        pass

    def set_load(self, mass, com, inertia) -> None:
        pass

    def automatic_error_recovery(self) -> None:
        if self.unplugged:
            raise NetworkException("libfranka: UDP receive: Timeout")
        self.recoveries += 1
        self.errors = Errors()
        self.mode = RobotMode.kIdle
        self.ms += 200  # recovery takes the robot a while

    def stop(self) -> None:
        pass


class Model:
    """libfranka's ``Model``: gravity zero, and a Coriolis torque easy to compute by hand,
    c_j = 2 q̇_j² [N·m] (0.02 N·m at the fake's 0.1 rad/s)."""

    def coriolis(self, state: RobotState) -> list:
        return [2.0 * v * v for v in state.dq]

    def gravity(self, state: RobotState) -> list:
        return [0.0] * 7


class Panda:
    """panda-python's ``Panda``: a ``Robot``, a cached state and ``raise_error``."""

    #: The robot the next ``Panda`` connects to (tests set it).
    next_robot: FakeRobot | None = None

    def __init__(self, hostname: str, name: str = "panda", realtime_config=None) -> None:
        self.hostname = hostname
        self.realtime_config = realtime_config
        self._robot = Panda.next_robot or FakeRobot()
        self._cached = self._robot.read_once()
        #: An error of panda-python's own controller thread (``raise_error`` raises it).
        self.pending_error: Exception | None = None

    def get_robot(self) -> FakeRobot:
        return self._robot

    def get_model(self) -> Model:
        return Model()

    def get_state(self) -> RobotState:
        return self._cached  # not refreshed by Robot.control

    def raise_error(self) -> None:
        error, self.pending_error = self.pending_error, None
        if error is not None:
            raise error


def install(monkeypatch) -> types.ModuleType:
    """Make ``import panda_py`` and ``import panda_py.libfranka`` give this fake."""
    libfranka = types.ModuleType("panda_py.libfranka")
    for obj in (RobotMode, Errors, Duration, RobotState, Torques, RealtimeConfig):
        setattr(libfranka, obj.__name__, obj)
    libfranka.Robot = FakeRobot
    module = types.ModuleType("panda_py")
    module.Panda = Panda
    module.libfranka = libfranka
    module.__version__ = "1.0.0-fake"
    monkeypatch.setitem(sys.modules, "panda_py", module)
    monkeypatch.setitem(sys.modules, "panda_py.libfranka", libfranka)
    return module
