"""Typed description of the slave's task (paper Fig. 5/6): table, holes, puck, obstacles, peg.

All positions are in the slave arm's base frame (``panda_link0``), in metres. The arm
stands on a riser, so the table top is the plane z = ``table_height`` (default 0.10 m
below the base): reaching down to the task then keeps joint 2 well away from the
shoulder singularity, where joints 1 and 3 align. Heights of objects are given above
the table top. Defaults keep every object within the Panda's comfortable reach with the
peg upright.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from haptwin.errors import ConfigError
from haptwin.ranges import Range

#: Obstacles the simulated scene can hold at once.
MAX_OBSTACLES = 8
#: Horizontal distance band from the arm's base axis [m] in which task objects may stand.
REACH_MIN_M = 0.30
REACH_MAX_M = 0.70
#: An obstacle's radius and height [m], and each of its axis coordinates [m] (the reach
#: band above is checked too): the console, the config file and ``ObstacleConfig``
#: accept these ranges.
OBSTACLE_RADIUS_M = Range(0.0, 0.1, low_open=True, unit="m")
OBSTACLE_HEIGHT_M = Range(0.0, 0.3, low_open=True, unit="m")
OBSTACLE_COORDINATE_M = Range(-REACH_MAX_M, REACH_MAX_M, unit="m")
#: Longest obstacle name [bytes of UTF-8]: names travel in the master's lab-link record
#: to the slave's keep-out (``control.ipc.obstacle_record``).
OBSTACLE_NAME_BYTES = 48
#: Two obstacles' discs this close to touching [m] touch (rounding of 0.60 − 0.56).
TOUCH_M = 1e-9


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(name, f"must be a positive finite number, got {value!r}")


def _check_xy(name: str, xy: tuple[float, float]) -> None:
    if len(xy) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) for v in xy):
        raise ConfigError(name, f"must be two finite numbers (x, y) in m, got {xy!r}")
    reach = math.hypot(*xy)
    if not REACH_MIN_M <= reach <= REACH_MAX_M:
        raise ConfigError(
            name,
            f"{reach:.3f} m from the base axis is outside the reachable band "
            f"[{REACH_MIN_M}, {REACH_MAX_M}] m",
        )


@dataclass(frozen=True)
class PegConfig:
    """The peg rigidly held by the slave's hand, its axis along the TCP z axis.

    Attributes:
        radius: [m].
        length: overall length [m].
        grip_depth: length [m] of peg above the TCP, held between the fingers.
        density: [kg/m³]; 2700 is aluminium.
    """

    radius: float = 0.010
    length: float = 0.12
    grip_depth: float = 0.03
    density: float = 2700.0

    def __post_init__(self) -> None:
        for name in ("radius", "length", "grip_depth", "density"):
            _check_positive(f"peg.{name}", getattr(self, name))
        if self.grip_depth >= self.length - 2 * self.radius:
            raise ConfigError("peg.grip_depth", "must leave some peg below the fingers")

    @property
    def tip_offset(self) -> float:
        """Distance [m] from the TCP to the peg tip along the TCP z axis."""
        return self.length - self.grip_depth

    @property
    def center_offset(self) -> float:
        """Distance [m] from the TCP to the peg's centre along the TCP z axis."""
        return self.length / 2 - self.grip_depth


class _HoledBlock:
    """What a block with a hole from its top has: a ``height`` and a hole ``depth`` [m]."""

    height: float
    depth: float

    @property
    def bottom_z(self) -> float:
        """Height [m] of the hole's bottom above the table (the block resting on it)."""
        return self.height - self.depth

    def _check_hole(self, where: str, positive: tuple[str, ...], height: str) -> None:
        """``ConfigError`` unless the fields ``positive`` are > 0 and the hole is
        shallower than the block (``height`` names the block's height in the message)."""
        for name in positive:
            _check_positive(f"{where}.{name}", getattr(self, name))
        if self.depth >= self.height:
            raise ConfigError(f"{where}.depth", f"must be smaller than {height}")


@dataclass(frozen=True)
class HoleBlockConfig(_HoledBlock):
    """A fixed block on the table with a square hole from its top.

    Attributes:
        xy: block centre on the table [m].
        half_width: half the block's outer side [m].
        height: block height [m].
        depth: hole depth from the block top [m].
    """

    xy: tuple[float, float]
    half_width: float = 0.04
    height: float = 0.06
    depth: float = 0.05

    def __post_init__(self) -> None:
        self._check_hole("hole", ("half_width", "height", "depth"), "the block height")


@dataclass(frozen=True)
class PuckConfig(_HoledBlock):
    """The sliding puck: a free square block with a hole for the peg.

    Attributes:
        start_xy, goal_xy: puck centre at the start and its target [m].
        goal_tolerance: radius [m] of the goal region around ``goal_xy``.
        half_width: half the puck's side [m]; height [m]; depth of its hole [m].
        mass: [kg]. friction: sliding friction coefficient against the table.
    """

    start_xy: tuple[float, float] = (0.60, -0.16)
    goal_xy: tuple[float, float] = (0.60, 0.16)
    goal_tolerance: float = 0.03
    half_width: float = 0.035
    height: float = 0.03
    depth: float = 0.022
    mass: float = 0.15
    friction: float = 0.3

    def __post_init__(self) -> None:
        _check_xy("puck.start_xy", self.start_xy)
        _check_xy("puck.goal_xy", self.goal_xy)
        names = ("goal_tolerance", "half_width", "height", "depth", "mass", "friction")
        self._check_hole("puck", names, "the puck height")


@dataclass(frozen=True)
class ObstacleConfig:
    """A static cylindrical obstacle standing on the table.

    Attributes:
        name: unique identifier, e.g. ``"obstacle_1"``.
        xy: axis position [m]; radius [m]; height [m].
    """

    name: str
    xy: tuple[float, float]
    radius: float = 0.02
    height: float = 0.06

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ConfigError("obstacle.name", f"must be a non-empty identifier, got {self.name!r}")
        if len(self.name.encode()) > OBSTACLE_NAME_BYTES:
            raise ConfigError(
                "obstacle.name",
                f"must be at most {OBSTACLE_NAME_BYTES} bytes long, got {self.name!r}",
            )
        _check_xy(f"obstacles.{self.name}.xy", self.xy)
        for key, allowed in (("radius", OBSTACLE_RADIUS_M), ("height", OBSTACLE_HEIGHT_M)):
            value = getattr(self, key)
            if value not in allowed:
                raise ConfigError(
                    f"obstacles.{self.name}.{key}", f"must lie in {allowed}, got {value!r}"
                )


def _default_obstacles() -> tuple[ObstacleConfig, ...]:
    # A slalom between the puck's start (y = -0.16) and goal (y = +0.16): the puck passes
    # between obstacle_3 and obstacle_1 (x = 0.57), then beyond obstacle_2 (x = 0.67),
    # keeping its peg 0.08 m or more from every obstacle axis on the way.
    return (
        ObstacleConfig("obstacle_1", (0.68, -0.06)),
        ObstacleConfig("obstacle_2", (0.56, 0.06)),
        ObstacleConfig("obstacle_3", (0.46, -0.06)),
    )


def check_apart(obstacle: ObstacleConfig, other: ObstacleConfig) -> None:
    """Raise ``ConfigError`` if the discs of ``obstacle`` and ``other`` overlap: their
    axes closer [m] than the sum of their radii (touching, to ``TOUCH_M``, is allowed).
    Two cylinders cannot stand in one place, and the simulated scene would push them
    apart."""
    apart = math.dist(obstacle.xy, other.xy)
    needed = obstacle.radius + other.radius
    if apart < needed - TOUCH_M:
        raise ConfigError(
            f"obstacles.{obstacle.name}",
            f"overlaps the obstacle {other.name}: their axes are {apart:.3f} m apart, "
            f"their radii need {needed:.3f} m",
        )


@dataclass(frozen=True)
class TaskLayout:
    """The whole task at the slave side (paper §V, Fig. 5): where everything stands.

    The peg goes from the start hole into the puck, slides the puck around the obstacles
    to its goal, and goes into the finish hole.

    Attributes:
        hole_clearance: gap [m] between the peg and each hole's wall, per side.
        table_height: z [m] of the table top in the slave's base frame, in [-0.4, 0].
        table_half_size: half extents (x, y) [m] of the table top, centred on ``table_center``.
    """

    start_hole: HoleBlockConfig = field(default_factory=lambda: HoleBlockConfig((0.50, -0.30)))
    finish_hole: HoleBlockConfig = field(default_factory=lambda: HoleBlockConfig((0.50, 0.30)))
    puck: PuckConfig = field(default_factory=PuckConfig)
    obstacles: tuple[ObstacleConfig, ...] = field(default_factory=_default_obstacles)
    peg: PegConfig = field(default_factory=PegConfig)
    hole_clearance: float = 0.002
    table_height: float = -0.10
    table_center: tuple[float, float] = (0.35, 0.0)
    table_half_size: tuple[float, float] = (0.55, 0.6)
    table_thickness: float = 0.04

    def __post_init__(self) -> None:
        _check_xy("start_hole.xy", self.start_hole.xy)
        _check_xy("finish_hole.xy", self.finish_hole.xy)
        _check_positive("hole_clearance", self.hole_clearance)
        if self.hole_clearance > 0.01:
            raise ConfigError("hole_clearance", "above 10 mm the peg no longer guides the hole")
        for name, half in (
            ("start_hole", self.start_hole.half_width),
            ("finish_hole", self.finish_hole.half_width),
            ("puck", self.puck.half_width),
        ):
            if self.hole_half_width >= half - 0.004:
                raise ConfigError(f"{name}.half_width", "walls around the hole would be under 4 mm")
        if not (math.isfinite(self.table_height) and -0.4 <= self.table_height <= 0.0):
            raise ConfigError("table_height", f"must lie in [-0.4, 0] m, got {self.table_height}")
        if len(self.obstacles) > MAX_OBSTACLES:
            raise ConfigError(
                "obstacles", f"at most {MAX_OBSTACLES} obstacles, got {len(self.obstacles)}"
            )
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise ConfigError("obstacles", f"names must be unique, got {names}")
        for i, obstacle in enumerate(self.obstacles):
            self.check_obstacle(obstacle)
            for other in self.obstacles[:i]:
                check_apart(obstacle, other)

    def at(self, xy: tuple[float, float], height: float = 0.0) -> np.ndarray:
        """Base-frame point [m], (3,), at ``xy`` and ``height`` above the table top."""
        return np.array([xy[0], xy[1], self.table_height + height])

    def obstacle_centres(self) -> np.ndarray:
        """Centres o_i of the obstacles [m], (N, 3), base frame: the points of eq. 1."""
        if not self.obstacles:
            return np.zeros((0, 3))
        return np.array([self.at(o.xy, o.height / 2) for o in self.obstacles])

    @property
    def hole_half_width(self) -> float:
        """Half the side [m] of every square hole (start, finish, puck)."""
        return self.peg.radius + self.hole_clearance

    def fixed_footprints(self) -> list[tuple[str, np.ndarray, float]]:
        """(name, centre xy, radius) of keep-out discs around the holes and the puck's path ends."""

        def disc(hw: float) -> float:
            return math.sqrt(2.0) * hw

        return [
            ("start_hole", np.array(self.start_hole.xy), disc(self.start_hole.half_width)),
            ("finish_hole", np.array(self.finish_hole.xy), disc(self.finish_hole.half_width)),
            ("puck start", np.array(self.puck.start_xy), disc(self.puck.half_width)),
            ("puck goal", np.array(self.puck.goal_xy), disc(self.puck.half_width)),
        ]

    def check_obstacle(self, obstacle: ObstacleConfig) -> None:
        """Raise ``ConfigError`` if ``obstacle`` overlaps a hole block or the puck's ends."""
        centre = np.array(obstacle.xy)
        for name, xy, radius in self.fixed_footprints():
            if np.linalg.norm(centre - xy) < radius + obstacle.radius:
                raise ConfigError(f"obstacles.{obstacle.name}", f"overlaps the {name}")


def layout_from_jsonable(value: object) -> TaskLayout:
    """The ``TaskLayout`` that ``serialize.to_jsonable`` wrote as ``value`` (a trial log's
    metadata holds it), checked as a new one is; ``ConfigError`` if it is not one."""
    try:
        d = dict(value)  # type: ignore[call-overload]

        def xy(v: object) -> tuple[float, float]:
            x, y = v  # type: ignore[misc]
            return float(x), float(y)

        def hole(h: dict) -> HoleBlockConfig:
            return HoleBlockConfig(**{**h, "xy": xy(h["xy"])})

        return TaskLayout(
            start_hole=hole(d["start_hole"]),
            finish_hole=hole(d["finish_hole"]),
            puck=PuckConfig(
                **{
                    **d["puck"],
                    "start_xy": xy(d["puck"]["start_xy"]),
                    "goal_xy": xy(d["puck"]["goal_xy"]),
                }
            ),
            obstacles=tuple(ObstacleConfig(**{**o, "xy": xy(o["xy"])}) for o in d["obstacles"]),
            peg=PegConfig(**d["peg"]),
            **{k: d[k] for k in ("hole_clearance", "table_height", "table_thickness")},
            table_center=xy(d["table_center"]),
            table_half_size=xy(d["table_half_size"]),
        )
    except ConfigError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError("layout", f"not a task layout: {exc!r}") from None
