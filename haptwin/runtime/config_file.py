"""The configuration file (TOML) of ``haptwin up``, ``trial``, ``study`` and ``doctor``:
each takes ``--config FILE``, reads it into one ``Settings`` and lets its flags override
it (``haptwin trial --config FILE`` runs the layout ``haptwin up --config FILE`` shows)::

    seed = 3                      # the simulated world's seed
    autopilot = false             # start with the simulated operator driving
    overrun = "report"            # latch | report: what a loop that keeps running late
                                  # does in simulation (report, the default: counts it,
                                  # stops nothing; real arms always latch)

    [coupling]
    condition = "position"        # none | position | torque
    weights = { real = 1.0, virtual = 0.5 }
    fixture = { gain = 4.0, distance = 0.07 }

    [[obstacles]]                 # replaces the default obstacles when present
    name = "post_a"
    x = 0.62
    y = -0.06
    radius = 0.02                 # optional
    height = 0.06                 # optional

A lab with two real arms adds the arms and what only they need; ``haptwin up`` then
drives the robots instead of the simulation (``control.lab_config``)::

    [master]
    robot = "fr3"                 # fr3 (pylibfranka) | panda (panda-python)
    address = "172.16.0.2"        # the robot's FCI address
    keep_out = { min = [0.7, -1.0, -0.4], max = [2.0, 1.0, 2.0] }  # [m], master base
                                  # frame: the person's side, kept clear at start-up
    table_z = -0.1                # [m] top of the master's table (default: [layout]'s)
    cpu = 2                       # optional: the CPU its arm process is pinned to
    gravity = "check"             # check | robot | haptwin: whose g(q) (ArmSpec.gravity)
    [slave]
    robot = "fr3"
    address = "172.16.0.3"
    cpu = 3
    hand = true                   # a Franka Hand holds the peg: grasp checked each tick
    [realtime]
    allow_no_rt = false           # true only for franky-sim or a rehearsal (--allow-no-rt)

    [coupling.slave]              # gains (defaults: paper §IV)
    kp = [240, 240, 240, 240, 100, 60, 20]
    kd = [20, 20, 20, 20, 12, 10, 6]
    [coupling.position]           # kp, kd of the joint angle coupling
    [coupling.torque]             # k_tau, squash_threshold
    [coupling.master_cap]         # tau_max (7) [N·m], force_max [N] (control.laws.master_cap)
    [limits]                      # tau_max (7), rate_max [N·m/s], watchdog_s, stop_damping (7),
                                  # each within the robot's own (control.robot_bounds)
    [payload]                     # what the slave carries (default: the task's peg)
    mass = 0.1                    # kg; com [m] and inertia [kg·m²] in the TCP frame
    [collision]                   # torque_lower/upper (7) [N·m], force_lower/upper (6) [N]
    [startup]                     # neutral_q (7), neutral_speed, align_speed, ... (StartupConfig)
    [link]                        # the arm processes over the network (Zenoh), not shared memory
    endpoint = "tcp/127.0.0.1:7447"   # where the master's process listens
    max_delay_ms = 10             # longest expected one-way delay: the watchdog waits longer;
                                  # above 20, condition "torque" needs passivity (below)
    key_file = "link.key"         # the link key (>= 32 hex digits); default $HAPTWIN_LINK_KEY
    passivity = "two-layer"       # top level: off | tdpa | two-layer (control.link.passivity),
                                  # both arms' energy accounting, simulated or real
    [layout]                      # task layout fields, e.g. table_height = -0.1,
    start_hole = { xy = [0.5, -0.3] }   # start_hole, finish_hole, puck, peg as tables
    [camera]                      # the participant screen's camera at the slave's table
    url = "http://10.0.0.5:8080/stream.mjpg"   # its MJPEG address (real slave; optional)
    [console]
    stream_clients = 16           # telemetry stream clients served at once (1-1000)

Every value is checked as the API checks it, typed first (``runtime.config_values``):
an unknown key, a value of the wrong type or shape, one outside its range or an
unreadable file is a ``ConfigError`` that names the key and what is allowed, and
nothing starts.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tomllib
from pathlib import Path
from urllib.parse import urlsplit

from haptwin.control import robot_bounds as bounds
from haptwin.control.config import (
    FIXTURE_DISTANCE_M,
    FIXTURE_GAIN_N,
    JOINT_KD,
    JOINT_KP,
    K_TAU,
    SQUASH_THRESHOLD_NM,
    WEIGHT,
    ChannelWeights,
    CouplingConfig,
    FixtureConfig,
    JointGains,
    KalmanNoise,
    SafetyConfig,
    TorqueCouplingConfig,
)
from haptwin.control.lab_config import (
    GRAVITY_SOURCES,
    KEEP_OUT_REACH_M,
    MAX_CPU,
    SIMULATED,
    ArmSpec,
    CollisionConfig,
    KeepOutBox,
    LabConfig,
    NetLinkConfig,
    StartupConfig,
)
from haptwin.control.laws.master_cap import FORCE_MAX_N, TAU_MAX_BOUND, MasterCap
from haptwin.control.limits import TorqueLimits
from haptwin.control.link.passivity import PassivityMode, check_torque_delay
from haptwin.control.payload import Payload
from haptwin.errors import ConfigError
from haptwin.runtime import config_values as v
from haptwin.runtime.pacing import LATCH, OVERRUN_POLICIES, REPORT
from haptwin.runtime.process import ProcessConfig
from haptwin.sim.world import SimConfig
from haptwin.task.layout import (
    OBSTACLE_COORDINATE_M,
    OBSTACLE_HEIGHT_M,
    OBSTACLE_RADIUS_M,
    ObstacleConfig,
    TaskLayout,
)

_LAB = {"master", "slave", "collision", "startup", "payload", "link", "realtime", "camera"}
_TOP = {
    "seed",
    "autopilot",
    "overrun",
    "passivity",
    "coupling",
    "obstacles",
    "limits",
    "layout",
} | _LAB
_TOP |= {"console"}  # the console's own table (``_console``)
#: Telemetry stream clients the console serves at once by default (``server.stream_hub``),
#: and the most a file may ask for.
STREAM_CLIENTS = 16
STREAM_CLIENTS_MAX = 1000
_COUPLING = {"condition", "weights", "fixture", "slave", "position", "torque", "master_cap"}
_LIMITS = {"tau_max", "rate_max", "watchdog_s", "stop_damping"}
_OBSTACLE = {"name", "x", "y", "radius", "height"}
#: Heaviest payload either robot may carry [kg] (FR3 and Panda: 3 kg).
PAYLOAD_MAX_KG = 3.0
_INF = math.inf
PASSIVITY_MODES = tuple(mode.value for mode in PassivityMode)


def _only(table: object, allowed: set[str], where: str) -> dict:
    table = v.table(where, table)
    unknown = set(table) - allowed
    if unknown:
        raise ConfigError(where, f"unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    return table


def _tuples(value: object) -> object:
    """TOML arrays as tuples (the config dataclasses hold tuples)."""
    if isinstance(value, list):
        return tuple(_tuples(x) for x in value)
    return value


def _like(current: object, value: object, where: str) -> object:
    """``value`` if it has the type of ``current`` (the default it replaces): a number for a
    number, an array of as many numbers for an array of numbers, and so on."""
    if isinstance(current, bool):
        return v.boolean(where, value)
    if v.is_number(current):
        return v.number(where, value, -_INF, _INF)
    if isinstance(current, str):
        return v.string(where, value)
    if isinstance(current, tuple) and all(v.is_number(c) for c in current):
        return v.numbers(where, value, len(current), -_INF, _INF)
    return _tuples(value)


def _build(cls: type, table: object, where: str, **extra: object) -> object:
    allowed = {f.name for f in dataclasses.fields(cls)}
    table = _only(table, allowed, where)
    try:
        return cls(**{k: _tuples(x) for k, x in table.items()}, **extra)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(where, str(exc)) from None


def _replace(obj: object, table: object, where: str) -> object:
    """``obj`` (a config dataclass) with the table's fields replaced, nested tables too."""
    table = _only(table, {f.name for f in dataclasses.fields(obj)}, where)
    changes = {}
    for key, value in table.items():
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = _replace(current, value, f"{where}.{key}")
        else:
            changes[key] = _like(current, value, f"{where}.{key}")
    try:
        return dataclasses.replace(obj, **changes)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(where, str(exc)) from None


def _joint_gains(current: JointGains, table: object, where: str) -> JointGains:
    table = _only(table, {"kp", "kd"}, where)
    kp = v.numbers_within(f"{where}.kp", table.get("kp", current.kp), 7, JOINT_KP)
    kd = v.numbers_within(f"{where}.kd", table.get("kd", current.kd), 7, JOINT_KD)
    return JointGains(kp=kp, kd=kd)


def _torque(current: TorqueCouplingConfig, table: object) -> TorqueCouplingConfig:
    where = "coupling.torque"
    table = _only(table, {"k_tau", "squash_threshold", "kalman", "calibrated"}, where)
    changes: dict[str, object] = {}
    if "k_tau" in table:
        changes["k_tau"] = v.numbers_within(f"{where}.k_tau", table["k_tau"], 7, K_TAU)
    if "squash_threshold" in table:
        changes["squash_threshold"] = v.within(
            f"{where}.squash_threshold", table["squash_threshold"], SQUASH_THRESHOLD_NM
        )
    if "calibrated" in table:
        changes["calibrated"] = v.boolean(f"{where}.calibrated", table["calibrated"])
    if "kalman" in table:
        kalman = _only(table["kalman"], {"process", "measurement"}, f"{where}.kalman")
        noise = current.kalman
        changes["kalman"] = KalmanNoise(
            process=v.numbers(
                f"{where}.kalman.process", kalman.get("process", noise.process), 7, 0.0, 1e7
            ),
            measurement=v.numbers(
                f"{where}.kalman.measurement",
                kalman.get("measurement", noise.measurement),
                7,
                0.0,
                100.0,
                low_open=True,
            ),
        )
    return dataclasses.replace(current, **changes)


def _coupling(table: object) -> CouplingConfig:
    table = _only(table, _COUPLING, "coupling")
    coupling = CouplingConfig()
    if "condition" in table:
        condition = v.string("coupling.condition", table["condition"])
        coupling = dataclasses.replace(coupling, condition=condition)
    if "weights" in table:
        weights = _only(table["weights"], {"real", "virtual"}, "coupling.weights")
        coupling = dataclasses.replace(
            coupling,
            weights=ChannelWeights(
                **{k: v.within(f"coupling.weights.{k}", x, WEIGHT) for k, x in weights.items()}
            ),
        )
    if "fixture" in table:
        fixture = _only(table["fixture"], {"gain", "distance"}, "coupling.fixture")
        gain = fixture.get("gain", coupling.fixture.gain)
        distance = fixture.get("distance", coupling.fixture.distance)
        coupling = dataclasses.replace(
            coupling,
            fixture=FixtureConfig(
                gain=v.within("coupling.fixture.gain", gain, FIXTURE_GAIN_N),
                distance=v.within("coupling.fixture.distance", distance, FIXTURE_DISTANCE_M),
            ),
        )
    for name in ("slave", "position"):
        if name in table:
            gains = _joint_gains(getattr(coupling, name), table[name], f"coupling.{name}")
            coupling = dataclasses.replace(coupling, **{name: gains})
    if "torque" in table:
        coupling = dataclasses.replace(coupling, torque=_torque(coupling.torque, table["torque"]))
    if "master_cap" in table:
        cap = _master_cap(coupling.master_cap, table["master_cap"])
        coupling = dataclasses.replace(coupling, master_cap=cap)
    return coupling


def _master_cap(current: MasterCap, table: object) -> MasterCap:
    """``[coupling.master_cap]``, within what protects the hand (``control.laws.master_cap``):
    ``force_max`` ≤ ISO/TS 15066's 140 N, each ``tau_max`` ≤ the default cap at 140 N."""
    where = "coupling.master_cap"
    table = _only(table, {"tau_max", "force_max"}, where)
    tau_max = v.numbers(
        f"{where}.tau_max",
        table.get("tau_max", current.tau_max),
        7,
        0.0,
        TAU_MAX_BOUND,
        low_open=True,
        unit="N·m (the default cap at ISO/TS 15066's 140 N for the hand)",
    )
    force = v.within(f"{where}.force_max", table.get("force_max", current.force_max), FORCE_MAX_N)
    return MasterCap(tau_max=tau_max, force_max=force)


def _limits(coupling: CouplingConfig, table: object) -> CouplingConfig:
    """The ``[limits]`` table, every value within the robot's own (``control.robot_bounds``)."""
    table = _only(table, _LIMITS, "limits")
    safety = coupling.safety
    tau_max = v.numbers(
        "limits.tau_max",
        table.get("tau_max", safety.limits.tau_max),
        7,
        0.0,
        bounds.TAU_MAX,
        low_open=True,
        unit="N·m",
    )
    rate_max = v.number(
        "limits.rate_max",
        table.get("rate_max", safety.limits.rate_max),
        0.0,
        bounds.RATE_MAX,
        low_open=True,
        unit="N·m/s",
    )
    watchdog_s = v.number(
        "limits.watchdog_s",
        table.get("watchdog_s", safety.watchdog_s),
        0.0,
        bounds.WATCHDOG_MAX_S,
        low_open=True,
        unit="s",
    )
    stop_damping = v.numbers(
        "limits.stop_damping",
        table.get("stop_damping", safety.stop_damping),
        7,
        bounds.STOP_DAMPING_MIN,
        bounds.STOP_DAMPING_MAX,
        unit="N·m·s/rad (below the least, a stop coasts: control.robot_bounds)",
    )
    safety = SafetyConfig(
        limits=TorqueLimits(tau_max=tau_max, rate_max=rate_max),
        watchdog_s=watchdog_s,
        stop_damping=stop_damping,
    )
    return dataclasses.replace(coupling, safety=safety)


def _obstacles(value: object) -> tuple[ObstacleConfig, ...]:
    if not isinstance(value, list):
        raise ConfigError("obstacles", "must be [[obstacles]] tables (name, x, y)")
    out = []
    for i, item in enumerate(value):
        where = f"obstacles[{i}]"
        o = _only(item, _OBSTACLE, where)
        missing = {"name", "x", "y"} - set(o)
        if missing:
            raise ConfigError(where, f"each needs name, x and y; missing {sorted(missing)}")
        out.append(
            ObstacleConfig(
                v.string(f"{where}.name", o["name"]),
                (
                    v.within(f"{where}.x", o["x"], OBSTACLE_COORDINATE_M),
                    v.within(f"{where}.y", o["y"], OBSTACLE_COORDINATE_M),
                ),
                v.within(f"{where}.radius", o.get("radius", 0.02), OBSTACLE_RADIUS_M),
                v.within(f"{where}.height", o.get("height", 0.06), OBSTACLE_HEIGHT_M),
            )
        )
    return tuple(out)


def _payload(table: object) -> Payload:
    table = _only(table, {"mass", "com", "inertia"}, "payload")
    if "mass" not in table:
        raise ConfigError("payload.mass", "is required in [payload] (kg)")
    zero = ((0.0, 0.0, 0.0),) * 3
    return Payload(
        mass=v.number("payload.mass", table["mass"], 0.0, PAYLOAD_MAX_KG, low_open=True, unit="kg"),
        com=v.numbers("payload.com", table.get("com", (0.0, 0.0, 0.0)), 3, -0.5, 0.5, unit="m"),
        inertia=v.matrix("payload.inertia", table.get("inertia", zero), 3, 3),
    )


def _arm(table: object, where: str) -> ArmSpec:
    # the master's start-up moves are checked against its table and the person's side
    extra = {"keep_out", "table_z"} if where == "master" else set()
    table = _only(table, {"robot", "address", "cpu", "gravity", "hand"} | extra, where)
    # a simulated arm's address is only its name
    for key in ("robot",) if table.get("robot") == SIMULATED else ("robot", "address"):
        if key not in table:
            raise ConfigError(f"{where}.{key}", f"is required in [{where}]")
    keep_out = None
    if "keep_out" in table:
        box = _only(table["keep_out"], {"min", "max"}, f"{where}.keep_out")
        if set(box) != {"min", "max"}:
            raise ConfigError(f"{where}.keep_out", "needs both min and max, [x, y, z] in m")
        reach = KEEP_OUT_REACH_M
        keep_out = KeepOutBox(
            min=v.numbers(f"{where}.keep_out.min", box["min"], 3, -reach, reach, unit="m"),
            max=v.numbers(f"{where}.keep_out.max", box["max"], 3, -reach, reach, unit="m"),
        )
    cpu = table.get("cpu")
    return ArmSpec(
        robot=v.string(f"{where}.robot", table["robot"]),
        address=v.string(f"{where}.address", table.get("address", "sim")),
        keep_out=keep_out,
        table_z=(
            None
            if "table_z" not in table
            else v.number(f"{where}.table_z", table["table_z"], -0.4, 0.0, unit="m")
        ),
        cpu=None if cpu is None else v.integer(f"{where}.cpu", cpu, 0, MAX_CPU),
        gravity=v.string(f"{where}.gravity", table.get("gravity", "check"), GRAVITY_SOURCES),
        hand=v.boolean(f"{where}.hand", table.get("hand", False)),
    )


def _lab(data: dict) -> LabConfig | None:
    present = _LAB & set(data)
    if not present:
        return None
    if not {"master", "slave"} <= present:
        raise ConfigError("config", "a lab needs both [master] and [slave] (robot, address)")
    payload = data.get("payload")
    return LabConfig(
        master=_arm(data["master"], "master"),
        slave=_arm(data["slave"], "slave"),
        collision=_build(CollisionConfig, data.get("collision", {}), "collision"),
        startup=_build(StartupConfig, data.get("startup", {}), "startup"),
        payload=None if payload is None else _payload(payload),
        link=None if "link" not in data else _build(NetLinkConfig, data["link"], "link"),
        allow_no_rt=_allow_no_rt(data.get("realtime", {})),
        camera_url=_camera_url(data["camera"]) if "camera" in data else None,
    )


def _camera_url(table: object) -> str:
    """``[camera] url``: an http(s) address of the slave's camera's MJPEG stream."""
    table = _only(table, {"url"}, "camera")
    if "url" not in table:
        raise ConfigError("camera.url", "give the MJPEG address of the camera at the slave's table")
    url = v.string("camera.url", table["url"])
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc or any(c in url for c in '"<> '):
        raise ConfigError("camera.url", f"must be an http(s) address, got {url!r}")
    return url


def _allow_no_rt(table: object) -> bool:
    table = _only(table, {"allow_no_rt"}, "realtime")
    return v.boolean("realtime.allow_no_rt", table.get("allow_no_rt", False))


#: What ``--config FILE`` says in the help of every command that takes it.
CONFIG_HELP = (
    "TOML file (see the README): world seed, autopilot, [coupling] condition, weights, "
    "fixture and gains, [[obstacles]], [layout], [limits]; with [master] and [slave], the "
    "real arms. Checked whole before anything starts: an unknown key or a bad value is "
    "refused, naming the key."
)


@dataclasses.dataclass(frozen=True)
class Settings:
    """What a config file sets, validated once: ``haptwin up``, ``trial``, ``study`` and
    ``doctor`` each start from one, their command-line flags overriding it.

    Attributes:
        process: the control process's configuration: the world (seed, task layout and
            obstacles), the coupling (condition, weights, fixture, gains, limits) and
            whether the simulated operator drives.
        lab: the two real arms, ``None`` for the simulation.
        path: the file read, ``None`` for the defaults.
        stream_clients: the console's telemetry stream clients served at once; one
            more is refused (``[console] stream_clients``).
    """

    process: ProcessConfig = dataclasses.field(default_factory=ProcessConfig)
    lab: LabConfig | None = None
    path: Path | None = None
    stream_clients: int = STREAM_CLIENTS

    @property
    def sim(self) -> SimConfig:
        """The simulated world: its seed and the task layout with its obstacles."""
        return self.process.sim

    @property
    def coupling(self) -> CouplingConfig:
        """The coupling: condition, channel weights, fixture, gains, limits."""
        return self.process.coupling


def add_config_option(parser: argparse.ArgumentParser, note: str = "") -> None:
    """The ``--config FILE`` option, the same for every command that takes it."""
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help=f"{CONFIG_HELP}{f' {note}' if note else ''}",
    )


def load_settings(path: Path | None) -> Settings:
    """The settings ``path`` describes, or the defaults for ``None``; ``ConfigError``
    naming the key for a missing file, an unknown key or a bad value."""
    if path is None:
        return Settings()
    data = _read(path)
    process, lab = _checked(data, path)
    return Settings(process=process, lab=lab, path=Path(path), stream_clients=_console(data))


def load_process_config(path: Path) -> ProcessConfig:
    """The control process configuration that ``path`` describes (its lab part, if any,
    is checked and left out: ``load_config`` returns it)."""
    return load_config(path)[0]


def load_config(path: Path) -> tuple[ProcessConfig, LabConfig | None]:
    """The configuration ``path`` describes, and its lab (``None``: the simulation)."""
    return _checked(_read(path), path)


def _read(path: Path) -> dict:
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError("config", f"no such file: {path}") from None
    except IsADirectoryError:
        raise ConfigError("config", f"{path} is a folder, not a TOML file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError("config", f"{path} is not a readable TOML file: {exc}") from None


def _console(data: dict) -> int:
    """``[console] stream_clients`` (the default without it)."""
    table = _only(data.get("console", {}), {"stream_clients"}, "console")
    value = table.get("stream_clients", STREAM_CLIENTS)
    return v.integer("console.stream_clients", value, 1, STREAM_CLIENTS_MAX)


def _checked(data: dict, path: Path) -> tuple[ProcessConfig, LabConfig | None]:
    try:
        return _parse(data)
    except ConfigError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError) as exc:  # a check we lack
        raise ConfigError("config", f"{path}: unusable value: {exc}") from None


def _parse(data: dict) -> tuple[ProcessConfig, LabConfig | None]:
    _only(data, _TOP, "config")
    _console(data)  # the console's own table: checked here too, read by load_settings
    sim = SimConfig()
    if "seed" in data:
        sim = dataclasses.replace(sim, seed=v.integer("seed", data["seed"], 0, 2**32 - 1))
    if "obstacles" in data:
        layout = dataclasses.replace(sim.scene.layout, obstacles=_obstacles(data["obstacles"]))
        sim = dataclasses.replace(sim, scene=dataclasses.replace(sim.scene, layout=layout))
    if "layout" in data:
        table = v.table("layout", data["layout"])
        if "obstacles" in table:
            raise ConfigError("layout.obstacles", "give obstacles as [[obstacles]] tables")
        layout = _replace(sim.scene.layout, table, "layout")
        assert isinstance(layout, TaskLayout)
        sim = dataclasses.replace(sim, scene=dataclasses.replace(sim.scene, layout=layout))
    coupling = _coupling(data.get("coupling", {}))
    if "limits" in data:
        coupling = _limits(coupling, data["limits"])
    autopilot = v.boolean("autopilot", data.get("autopilot", False))
    lab = _lab(data)
    overrun = v.string(
        "overrun", data.get("overrun", LATCH if lab is not None else REPORT), OVERRUN_POLICIES
    )
    if lab is not None and overrun != LATCH:
        raise ConfigError("overrun", "real arms' loops are watched by their driver (libfranka)")
    passivity = v.string("passivity", data.get("passivity", "off"), PASSIVITY_MODES)
    if lab is not None and lab.link is not None:
        check_torque_delay(coupling.condition, lab.link.max_delay_ms / 1000.0, passivity)
    config = ProcessConfig(
        sim=sim, coupling=coupling, autopilot=autopilot, overrun=overrun, passivity=passivity
    )
    return config, lab
