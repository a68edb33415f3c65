"""Task registration: the layout measured on the real table with the slave's peg.

The experimenter guides the slave's peg (hand-guiding the master, or the console's hand
target) to each part of the task and the console takes the slave's measured peg tip
there (its forward kinematics, slave base frame) as that part's place:

- ``table``: the tip touching the table top: ``table_height`` = the tip's z;
- ``start_hole``, ``finish_hole``: the tip resting on the hole's bottom: the block's
  centre is the tip's (x, y) and its height puts the bottom at the tip's z
  (``height = z - table_height + depth``);
- ``puck``: the tip resting in the puck's hole, the puck on the table where the trial
  starts: its start (x, y); the goal keeps its offset from the start.

Register the table first: the blocks' heights are taken above it. The other sizes
(block sides, depths, clearance) stay the configuration's; each registration gives a
whole new ``TaskLayout``, checked as a configured one is (``ConfigError`` naming what is
wrong, nothing changed).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from haptwin.errors import ConfigError
from haptwin.task.layout import TaskLayout

#: What can be registered, in the order a lab registers them.
POINTS = ("table", "start_hole", "finish_hole", "puck")


def registered(layout: TaskLayout, point: str, tip: np.ndarray) -> TaskLayout:
    """``layout`` with ``point`` placed at the measured peg tip ``tip`` [m], (3,), slave
    base frame."""
    if point not in POINTS:
        raise ConfigError("point", f"must be one of {', '.join(POINTS)}, got {point!r}")
    tip = np.asarray(tip, dtype=float)
    if tip.shape != (3,) or not all(math.isfinite(v) for v in tip):
        raise ConfigError("tip", f"the measured peg tip is not a finite point: {tip}")
    x, y, z = (float(v) for v in tip)
    if point == "table":
        return dataclasses.replace(layout, table_height=z)
    if point == "puck":
        puck = layout.puck
        dx, dy = puck.goal_xy[0] - puck.start_xy[0], puck.goal_xy[1] - puck.start_xy[1]
        moved = dataclasses.replace(puck, start_xy=(x, y), goal_xy=(x + dx, y + dy))
        return dataclasses.replace(layout, puck=moved)
    hole = getattr(layout, point)
    height = z - layout.table_height + hole.depth
    if height <= hole.depth:
        raise ConfigError(
            point,
            f"the peg tip (z = {z:.3f} m) is not above the table (z = "
            f"{layout.table_height:.3f} m): rest it on the hole's bottom, or register "
            "the table first",
        )
    block = dataclasses.replace(hole, xy=(x, y), height=height)
    return dataclasses.replace(layout, **{point: block})


def points_of(layout: TaskLayout) -> dict[str, object]:
    """What registration sets, as plain data (saved in the data folder, shown by the API)."""
    return {
        "table_height": layout.table_height,
        "start_hole": {"xy": list(layout.start_hole.xy), "height": layout.start_hole.height},
        "finish_hole": {"xy": list(layout.finish_hole.xy), "height": layout.finish_hole.height},
        "puck": {"start_xy": list(layout.puck.start_xy), "goal_xy": list(layout.puck.goal_xy)},
    }


def with_points(layout: TaskLayout, points: dict) -> TaskLayout:
    """``layout`` with the registered ``points`` (``points_of``'s shape) put in, checked."""
    try:
        start, finish, puck = points["start_hole"], points["finish_hole"], points["puck"]
        return dataclasses.replace(
            layout,
            table_height=float(points["table_height"]),
            start_hole=dataclasses.replace(
                layout.start_hole, xy=_xy(start["xy"]), height=float(start["height"])
            ),
            finish_hole=dataclasses.replace(
                layout.finish_hole, xy=_xy(finish["xy"]), height=float(finish["height"])
            ),
            puck=dataclasses.replace(
                layout.puck, start_xy=_xy(puck["start_xy"]), goal_xy=_xy(puck["goal_xy"])
            ),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError("layout", f"registered points unusable: {exc!r}") from None


def _xy(value: object) -> tuple[float, float]:
    x, y = value  # type: ignore[misc]
    return float(x), float(y)
