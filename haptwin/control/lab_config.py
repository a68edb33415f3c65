"""Typed configuration of a lab with two real arms: which robots, where, and how they start.

Read from the ``[master]``, ``[slave]``, ``[collision]``, ``[startup]`` and ``[payload]``
tables of a config file (``runtime.config_file``); every value is checked here and a bad
one raises ``ConfigError`` naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.arm_watch import LOST_S
from haptwin.control.config import JOINT_KD, JOINT_KP
from haptwin.control.limits import JointLimits
from haptwin.control.payload import Payload
from haptwin.control.safety import JOINT_MARGIN
from haptwin.errors import ConfigError

#: Robot types and the Python package that drives each.
ROBOT_TYPES = {"fr3": "pylibfranka", "panda": "panda_py"}
#: Extras that install each driver's package.
EXTRAS = {"fr3": ".[fr3]", "panda": ".[panda]"}


@dataclass(frozen=True)
class ArmSpec:
    """One real arm.

    Attributes:
        robot: ``"fr3"`` (Franka Research 3, pylibfranka) or ``"panda"`` (Franka Emika
            Robot, system 4.x, panda-python with its bundled libfranka 0.9.2).
        address: the robot controller's IP address or host name (the FCI address).
    """

    robot: str
    address: str

    def __post_init__(self) -> None:
        if not isinstance(self.robot, str) or self.robot not in ROBOT_TYPES:
            raise ConfigError(
                "robot", f"unknown robot {self.robot!r}; valid: {sorted(ROBOT_TYPES)}"
            )
        if not isinstance(self.address, str) or not self.address.strip():
            raise ConfigError(
                "address", f"must be a robot's IP address or host name, got {self.address!r}"
            )


def _real(value: object) -> bool:
    """A finite real number; ``true``/``false`` are not numbers."""
    return (
        isinstance(value, int | float | np.floating | np.integer)
        and not isinstance(value, bool | np.bool_)
        and math.isfinite(value)
    )


def _array(name: str, values: object, n: int, low: float, high: float) -> None:
    ok = isinstance(values, tuple | list | np.ndarray) and len(values) == n
    ok = ok and all(_real(x) and low <= x <= high for x in values)
    if not ok:
        raise ConfigError(name, f"must be {n} numbers, each in [{low}, {high}], got {values!r}")


def _seven(name: str, values: tuple[float, ...], low: float, high: float) -> None:
    _array(name, values, 7, low, high)


def _six(name: str, values: tuple[float, ...], low: float, high: float) -> None:
    _array(name, values, 6, low, high)


@dataclass(frozen=True)
class CollisionConfig:
    """The robots' own collision reflex thresholds (libfranka ``setCollisionBehavior``).

    A joint torque [N·m] or end-effector force [N] beyond ``upper`` stops the arm with a
    reflex (our watch then stops the other arm too); beyond ``lower`` counts as contact.
    Teleoperation with a human on the master needs them well above the defaults for
    position control.
    """

    torque_lower: tuple[float, ...] = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    torque_upper: tuple[float, ...] = (40.0, 40.0, 36.0, 36.0, 32.0, 28.0, 24.0)
    force_lower: tuple[float, ...] = (20.0,) * 6
    force_upper: tuple[float, ...] = (40.0,) * 6

    def __post_init__(self) -> None:
        _seven("collision.torque_lower", self.torque_lower, 0.0, 200.0)
        _seven("collision.torque_upper", self.torque_upper, 0.0, 200.0)
        _six("collision.force_lower", self.force_lower, 0.0, 400.0)
        _six("collision.force_upper", self.force_upper, 0.0, 400.0)
        if np.any(np.asarray(self.torque_lower) > np.asarray(self.torque_upper)) or np.any(
            np.asarray(self.force_lower) > np.asarray(self.force_upper)
        ):
            raise ConfigError("collision", "each lower threshold must not exceed its upper one")


def _positive(name: str, value: float, high: float) -> None:
    if not (_real(value) and 0 < value <= high):
        raise ConfigError(name, f"must lie in (0, {high}], got {value!r}")


@dataclass(frozen=True)
class StartupConfig:
    """The start-up sequence and the per-tick watch (``control.startup``, ``control.arm_watch``).

    Attributes:
        neutral_q: the neutral pose [rad], (7,), of both arms; ``None``: the task layout's
            (peg in the start hole). ``LabConfig`` checks it against each named robot's
            own joint limits (``control.limits``; the Panda's and the FR3's differ).
        neutral_speed: peak joint speed [rad/s] of the move to the neutral pose.
        neutral_tolerance: largest joint error [rad] at which an arm counts as there.
        align_speed: fastest joint speed [rad/s] of the slave's reference while it
            converges to the master before coupling.
        align_tolerance: largest joint difference [rad] at which coupling engages.
        phase_timeout_s: longest a start-up phase may take [s] before it fails.
        min_success_rate: lowest ``control_command_success_rate`` the watch accepts.
        success_rate_ticks: ticks in a row below ``min_success_rate`` that make a fault
            (one dip is a late packet, not yet a broken link).
        lost_command_s: longest time [s] on the robot's clock without a command of ours
            confirmed in ``tau_J_d`` before the arm stops (``ArmWatch``). The default, 15
            ms, comes before a real robot stops by itself (20 lost commands in a row);
            a simulated robot that is not real time (franky-sim on a shared machine)
            needs more, since any stall of the machine is a stretch of lost commands.
        hold_kp, hold_kd: joint PD [N·m/rad], [N·m·s/rad] of the move and of the hold.
        approach_height: height [m] of the peg tip above the start block's top at the
            pose the slave moves to first, before it descends into the hole.
        descent_speed: peak speed [m/s] of the vertical descent into the start hole.
        descent_step: distance [m] between the descent's inverse-kinematics points.
        clearance: distance [m] the slave's start-up motions keep from the table, the
            blocks and the obstacles (``control.path_check``).
    """

    neutral_q: tuple[float, ...] | None = None
    neutral_speed: float = 0.3
    neutral_tolerance: float = 0.03
    align_speed: float = 0.1
    align_tolerance: float = 0.02
    phase_timeout_s: float = 30.0
    min_success_rate: float = 0.8
    success_rate_ticks: int = 50
    lost_command_s: float = LOST_S
    hold_kp: tuple[float, ...] = (300.0, 300.0, 300.0, 300.0, 120.0, 80.0, 30.0)
    hold_kd: tuple[float, ...] = (25.0, 25.0, 25.0, 25.0, 12.0, 10.0, 5.0)
    approach_height: float = 0.03
    descent_speed: float = 0.02
    descent_step: float = 0.005
    clearance: float = 0.01

    def __post_init__(self) -> None:
        if self.neutral_q is not None:
            _seven("startup.neutral_q", self.neutral_q, -3.2, 4.6)
        _positive("startup.neutral_speed", self.neutral_speed, 1.0)
        _positive("startup.neutral_tolerance", self.neutral_tolerance, 0.2)
        _positive("startup.align_speed", self.align_speed, 0.5)
        _positive("startup.align_tolerance", self.align_tolerance, 0.2)
        _positive("startup.phase_timeout_s", self.phase_timeout_s, 600.0)
        _positive("startup.min_success_rate", self.min_success_rate, 1.0)
        ticks = self.success_rate_ticks
        if not isinstance(ticks, int) or isinstance(ticks, bool) or not 1 <= ticks <= 1000:
            raise ConfigError("startup.success_rate_ticks", "must be an integer in [1, 1000]")
        _positive("startup.lost_command_s", self.lost_command_s, 1.0)
        _seven("startup.hold_kp", self.hold_kp, JOINT_KP.low, JOINT_KP.high)
        _seven("startup.hold_kd", self.hold_kd, JOINT_KD.low, JOINT_KD.high)
        _positive("startup.approach_height", self.approach_height, 0.2)
        _positive("startup.descent_speed", self.descent_speed, 0.1)
        _positive("startup.descent_step", self.descent_step, 0.02)
        _positive("startup.clearance", self.clearance, 0.05)


#: Where the network link listens by default (Zenoh's own port).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: Longest one-way delay [ms] a lab may declare for its network link.
MAX_LINK_DELAY_MS = 500.0
#: Which arm processes a host runs (``NetLinkConfig.here``).
HOST_SIDES = ("both", "master", "slave")


def _endpoint(name: str, value: object) -> None:
    ok = isinstance(value, str) and value.startswith("tcp/")
    host, _, port = value[4:].rpartition(":") if ok else ("", "", "")
    if not (ok and host and port.isdigit() and 0 < int(port) < 65536):
        raise ConfigError(name, f"must be tcp/<host>:<port>, got {value!r}")


@dataclass(frozen=True)
class NetLinkConfig:
    """The network link between the two arm processes (``[link]``, ``control.ipc.net_peer``).

    Without it the arm processes exchange their records through shared memory.

    Attributes:
        endpoint: the Zenoh endpoint the slave's process connects to, where the master's
            listens, ``tcp/<host>:<port>``.
        listen: the endpoint the master's process listens on; ``None``: ``endpoint``
            (give it when the slave reaches the master through another address; keep
            it on the lab network's interface, not ``0.0.0.0``).
        here: which arm processes this host runs: ``"both"`` (one PC, the link over
            loopback), or ``"master"`` or ``"slave"`` (two PCs, each with its robot and
            its console; the master's console takes the commands and the reset).
        max_delay_ms: the longest one-way delay [ms] the link is expected to have; the
            stale-packet watchdog waits this much longer (every record is at least that
            old when it arrives).
        key_file: a file holding the link key (at least 32 hex digits), the same on
            both hosts; ``None``: ``$HAPTWIN_LINK_KEY``, else a fresh key per start.
    """

    endpoint: str = DEFAULT_ENDPOINT
    listen: str | None = None
    here: str = "both"
    max_delay_ms: float = 10.0
    key_file: str | None = None

    def __post_init__(self) -> None:
        _endpoint("link.endpoint", self.endpoint)
        if self.listen is not None:
            _endpoint("link.listen", self.listen)
        if self.here not in HOST_SIDES:
            raise ConfigError("link.here", f"must be one of {list(HOST_SIDES)}, got {self.here!r}")
        if not (_real(self.max_delay_ms) and 0 <= self.max_delay_ms <= MAX_LINK_DELAY_MS):
            raise ConfigError(
                "link.max_delay_ms",
                f"must lie in [0, {MAX_LINK_DELAY_MS}], got {self.max_delay_ms!r}",
            )
        if self.key_file is not None and not (isinstance(self.key_file, str) and self.key_file):
            raise ConfigError("link.key_file", f"must be a file's path, got {self.key_file!r}")

    @property
    def local_roles(self) -> tuple[str, ...]:
        """The arms whose processes run on this host."""
        return ("master", "slave") if self.here == "both" else (self.here,)

    @property
    def listen_endpoint(self) -> str:
        """Where the master's process listens."""
        return self.endpoint if self.listen is None else self.listen

    def watchdog_s(self, watchdog_s: float) -> float:
        """The stale-packet watchdog [s] over this link: ``watchdog_s`` counted from the
        longest expected delay (capped at the 1 s a ``SafetyConfig`` allows)."""
        return min(1.0, watchdog_s + self.max_delay_ms / 1000.0)


@dataclass(frozen=True)
class LabConfig:
    """Two real arms.

    Attributes:
        master, slave: the arms.
        collision: both robots' collision thresholds.
        startup: the start-up sequence and the watch.
        payload: what the slave carries, told to its robot (``setLoad``) and to our
            model; ``None``: the task's peg.
        link: the network link between the arm processes; ``None``: shared memory.
    """

    master: ArmSpec
    slave: ArmSpec
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    startup: StartupConfig = field(default_factory=StartupConfig)
    payload: Payload | None = None
    link: NetLinkConfig | None = None

    def __post_init__(self) -> None:
        if (self.master.robot, self.master.address) == (self.slave.robot, self.slave.address):
            raise ConfigError("slave.address", "master and slave must be two different robots")
        if self.startup.neutral_q is not None:
            for role in ("master", "slave"):
                self._check_neutral(role)

    def _check_neutral(self, role: str) -> None:
        """``startup.neutral_q`` at least ``JOINT_MARGIN`` inside ``role``'s robot's joint
        limits, as its arm process checks it before it moves (``runtime.arm_process``)."""
        robot = self.arm(role).robot
        outside = JointLimits.of(robot).outside(np.asarray(self.startup.neutral_q), JOINT_MARGIN)
        if outside:
            raise ConfigError("startup.neutral_q", f"for the {role} ({robot}): {outside}")

    def arm(self, role: str) -> ArmSpec:
        """The spec of ``role`` (``"master"`` or ``"slave"``)."""
        return {"master": self.master, "slave": self.slave}[role]
