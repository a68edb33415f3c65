"""Typed configuration of a lab with two real arms: which robots, where, and how they start.

Read from the ``[master]``, ``[slave]``, ``[collision]``, ``[startup]`` and ``[payload]``
tables of a config file (``runtime.config_file``); every value is checked here and a bad
one raises ``ConfigError`` naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.arm.arm_watch import LOST_S
from haptwin.control.arm.safety import JOINT_MARGIN
from haptwin.control.config import JOINT_KD, JOINT_KP
from haptwin.control.limits import JointLimits
from haptwin.control.payload import Payload
from haptwin.errors import ConfigError

#: Robot types and the Python package that drives each.
ROBOT_TYPES = {"fr3": "pylibfranka", "panda": "panda_py", "sim": "mujoco"}
#: Extras that install each driver's package.
EXTRAS = {"fr3": ".[fr3]", "panda": ".[panda]", "sim": "."}
#: The robot type of a simulated arm (``sim.lab_arm``): a lab of simulated arms.
SIMULATED = "sim"
#: Whose gravity an arm's start-up uses (``ArmSpec.gravity``).
GRAVITY_SOURCES = ("check", "robot", "haptwin")
#: Highest CPU number a lab file may name.
MAX_CPU = 1023


#: Fastest joint speed [rad/s] of the master's start-up moves, whatever
#: ``StartupConfig.neutral_speed`` says: slow enough that a person beside it can follow
#: it and that its own inertia reads as next to nothing in τ_ext (a push stands out).
MASTER_JOINT_SPEED_MAX = 0.2
#: Fastest speed [m/s] of the master's handle in its start-up moves: ISO 10218-1:2011,
#: 5.6, caps a robot's reduced speed near a person at 0.25 m/s; the master keeps to 0.1.
MASTER_HANDLE_SPEED_MAX = 0.1
#: Farthest a keep-out box's corner may lie from the master's base [m].
KEEP_OUT_REACH_M = 3.0


@dataclass(frozen=True)
class KeepOutBox:
    """A box the master's start-up moves keep clear of (the person's side), in the
    master's base frame [m]: every checked point of the arm stays out of it
    (``control.arm.path_check``).

    Attributes:
        min: its lowest corner (x, y, z).
        max: its highest corner (x, y, z), above ``min`` on every axis.
    """

    min: tuple[float, float, float]
    max: tuple[float, float, float]

    def __post_init__(self) -> None:
        reach = KEEP_OUT_REACH_M
        _array("master.keep_out.min", self.min, 3, -reach, reach)
        _array("master.keep_out.max", self.max, 3, -reach, reach)
        if not all(lo < hi for lo, hi in zip(self.min, self.max, strict=True)):
            raise ConfigError(
                "master.keep_out",
                f"max must exceed min on every axis, got min={list(self.min)}, "
                f"max={list(self.max)}",
            )


@dataclass(frozen=True)
class ArmSpec:
    """One real arm.

    Attributes:
        robot: ``"fr3"`` (Franka Research 3, pylibfranka), ``"panda"`` (Franka Emika
            Robot, system 4.x, panda-python with its bundled libfranka 0.9.2) or
            ``"sim"`` (a simulated Panda in a world of its own, ``sim.lab_arm``).
        address: the robot controller's IP address or host name (the FCI address); a
            simulated arm's is its name (``"sim"`` unless the file names one).
        keep_out: the master only: the box on the person's side that its start-up moves
            keep clear of; ``None``: none (the table and its base are still checked).
        table_z: the master only: height [m] of the top of the table it stands on, in its
            base frame (0: the base stands on it), in [-0.4, 0]; ``None``: the task
            layout's ``table_height``, as for the slave (equal joint angles put the
            handle where the slave's peg is, so the master stands as the slave does).
        cpu: the CPU its arm process is pinned to (``sched_setaffinity``); ``None``:
            not pinned. Each arm's own CPU, ideally an isolated one (``isolcpus``).
        gravity: whose g(q) the arm uses: ``"check"`` (the robot's, refused at start-up
            when it differs from haptwin's by more than 0.5 N·m on a joint),
            ``"robot"`` or ``"haptwin"`` (named in the file: used without that check;
            the difference is still reported).
        hand: a Franka Hand is fitted and holds the peg: its width and ``is_grasped``
            are checked before start-up and each tick (``drivers.grasp``).
    """

    robot: str
    address: str = ""
    keep_out: KeepOutBox | None = None
    table_z: float | None = None
    cpu: int | None = None
    gravity: str = "check"
    hand: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.robot, str) or self.robot not in ROBOT_TYPES:
            raise ConfigError(
                "robot", f"unknown robot {self.robot!r}; valid: {sorted(ROBOT_TYPES)}"
            )
        if self.robot == SIMULATED and self.address == "":
            object.__setattr__(self, "address", "sim")
        if not isinstance(self.address, str) or not self.address.strip():
            raise ConfigError(
                "address", f"must be a robot's IP address or host name, got {self.address!r}"
            )
        if self.keep_out is not None and not isinstance(self.keep_out, KeepOutBox):
            raise ConfigError("master.keep_out", "must be a table {min = [x, y, z], max = [...]}")
        if self.table_z is not None and not (_real(self.table_z) and -0.4 <= self.table_z <= 0):
            raise ConfigError("master.table_z", f"must lie in [-0.4, 0] m, got {self.table_z!r}")
        cpu = self.cpu
        if cpu is not None and (
            not isinstance(cpu, int) or isinstance(cpu, bool) or not 0 <= cpu <= MAX_CPU
        ):
            raise ConfigError("cpu", f"must be a CPU number in [0, {MAX_CPU}], got {cpu!r}")
        if self.gravity not in GRAVITY_SOURCES:
            raise ConfigError(
                "gravity", f"must be one of {list(GRAVITY_SOURCES)}, got {self.gravity!r}"
            )
        if not isinstance(self.hand, bool):
            raise ConfigError("hand", f"must be true or false, got {self.hand!r}")
        if self.hand and self.robot == SIMULATED:
            raise ConfigError("hand", "a simulated arm has no Franka Hand: leave hand out")

    @property
    def simulated(self) -> bool:
        """A simulated arm (``sim.lab_arm``), not a robot."""
        return self.robot == SIMULATED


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
    """The start-up sequence and the per-tick watch (``control.arm.startup``,
    ``control.arm.arm_watch``).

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
            blocks and the obstacles, and the master's from its table, its base and its
            keep-out box (``control.arm.path_check``).
        push_torque: external torque τ_ext = τ_J − g [N·m], (7,), on any joint of the
            master above which its start-up move pauses (``control.arm.startup.PushWatch``):
            about 16 N at the handle on the shoulder and elbow joints (0.5 m), 24 N on
            the wrist's (0.125 m). The move resumes on the console's word.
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
    push_torque: tuple[float, ...] = (8.0, 8.0, 8.0, 8.0, 3.0, 3.0, 3.0)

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
        _seven("startup.push_torque", self.push_torque, 0.5, 40.0)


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
        camera_url: the MJPEG address of a camera at the slave's table, shown on the
            participant's screen (``/participant``); ``None``: a simulated slave's
            camera is rendered, a real one's workspace has none.
        allow_no_rt: start the arms on a machine that is not set up for real time
            (franky-sim, a lab rehearsal): libfranka's ``kIgnore``, no refusal for a
            missing ``SCHED_FIFO``, governor or kernel, and the console says so in red.
            Never with a person at the master. ``[realtime] allow_no_rt`` or
            ``--allow-no-rt``.
        registered: whether the task layout's start hole was registered on this table
            (``haptwin up`` sets it from the data folder's layout file,
            ``layout_store.registered_points``). Until it is, both arms stop at the
            approach height above the start hole and couple there; nothing descends
            into a hole whose place was never measured.
    """

    master: ArmSpec
    slave: ArmSpec
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    startup: StartupConfig = field(default_factory=StartupConfig)
    payload: Payload | None = None
    link: NetLinkConfig | None = None
    allow_no_rt: bool = False
    registered: bool = False
    camera_url: str | None = None

    @property
    def simulated(self) -> bool:
        """Both arms are simulated (``sim.lab_arm``): their start-up motions may be
        confirmed automatically (``ProcessConfig.autoconfirm``); a real arm's never."""
        return self.master.simulated and self.slave.simulated

    def __post_init__(self) -> None:
        if not isinstance(self.registered, bool):
            raise ConfigError("registered", "must be true or false")
        same = (self.master.robot, self.master.address) == (self.slave.robot, self.slave.address)
        if same and not self.master.simulated:  # two simulated arms are two worlds
            raise ConfigError("slave.address", "master and slave must be two different robots")
        if self.master.cpu is not None and self.master.cpu == self.slave.cpu:
            raise ConfigError("slave.cpu", "each arm process needs a CPU of its own")
        if not isinstance(self.allow_no_rt, bool):
            raise ConfigError("realtime.allow_no_rt", "must be true or false")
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
