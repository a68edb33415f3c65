"""The paper's task as segments with sub-goals, and its fine / gross workspace regions (§V).

A trial goes forward (start hole → finish hole, ``Direction``) or back: going back is
the same task on the layout with the holes and the puck's two ends exchanged
(``directed_layout``). Segments, in order: lift the peg out of the start hole, move
over the puck, insert into the puck, slide the puck around the obstacles to its goal,
lift out of the puck, move over the finish hole, insert into it. Sub-goals are judged
on the simulation's state (the peg tip and the puck as they really are), as a person
watching the slave.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass

import numpy as np

from haptwin.errors import NamedChoice
from haptwin.task.layout import TaskLayout

#: Height [m] above a block or puck top at which the peg travels between holes.
TRAVEL_CLEARANCE = 0.03
#: Tolerance [m] on the peg tip's height for "at the bottom of a hole".
BOTTOM_TOLERANCE = 0.002
#: Radius [m] around a hole's axis of the fine-manipulation columns (the paper's Fig. 6:
#: "the fine manipulation regions involved the peg-in-the-hole operations").
FINE_RADIUS = 0.02
#: Height [m] above a hole's rim up to which its column is fine: where the peg is lifted
#: out of a hole and lowered into one (``TRAVEL_CLEARANCE``); transfers run above it.
FINE_HEIGHT = TRAVEL_CLEARANCE


class Direction(NamedChoice, enum.StrEnum, parameter="direction"):
    """Which way a trial goes: the paper's participants went start → finish and back."""

    FORWARD = "forward"
    BACK = "back"

    @classmethod
    def of_trial(cls, index: int) -> Direction:
        """Trials alternate: the 0th (and every even one) forward, odd ones back."""
        return cls.BACK if index % 2 else cls.FORWARD


def directed_layout(layout: TaskLayout, direction: Direction) -> TaskLayout:
    """``layout`` as a trial in ``direction`` sees it: going back, the finish hole is
    where the peg starts, the puck starts at its goal and slides back to its start, and
    the peg ends in the start hole."""
    if Direction.parse(direction) is Direction.FORWARD:
        return layout
    puck = dataclasses.replace(
        layout.puck, start_xy=layout.puck.goal_xy, goal_xy=layout.puck.start_xy
    )
    return dataclasses.replace(
        layout, start_hole=layout.finish_hole, finish_hole=layout.start_hole, puck=puck
    )


class Segment(enum.IntEnum):
    """Task segments in order; the value is what trial logs store."""

    LIFT_START = 0
    TO_PUCK = 1
    INSERT_PUCK = 2
    SLIDE = 3
    LIFT_PUCK = 4
    TO_FINISH = 5
    INSERT_FINISH = 6
    DONE = 7

    @property
    def label(self) -> str:
        """Lower-case name, e.g. ``"insert_puck"``."""
        return self.name.lower()


@dataclass(frozen=True, slots=True)
class TaskView:
    """What the operator sees of the slave's side, in the slave's base frame [m].

    Attributes:
        peg_tip: (3,). puck: centre of the puck's base, (3,).
        puck_bottom: bottom of the puck's hole, (3,).
    """

    peg_tip: np.ndarray
    puck: np.ndarray
    puck_bottom: np.ndarray


def horizontal_distance(a: np.ndarray, b: np.ndarray | tuple[float, float]) -> float:
    """Distance [m] between the (x, y) of ``a`` and of ``b``: ``np.hypot`` of the two
    differences, on plain floats (the rounding of ``np.hypot(*(a[:2] - b[:2]))``)."""
    ax, ay = a.tolist()[:2]
    bx, by = (b.tolist() if isinstance(b, np.ndarray) else list(b))[:2]
    return float(np.hypot(ax - bx, ay - by))


class TaskGeometry:
    """Fixed points of the task derived from a ``TaskLayout`` (slave base frame, metres)."""

    def __init__(self, layout: TaskLayout) -> None:
        self.layout = layout
        start, finish, puck = layout.start_hole, layout.finish_hole, layout.puck
        self.start_bottom = layout.at(start.xy, start.bottom_z)
        self.finish_bottom = layout.at(finish.xy, finish.bottom_z)
        self.start_travel_z = layout.at(start.xy, start.height + TRAVEL_CLEARANCE)[2]
        self.finish_travel_z = layout.at(finish.xy, finish.height + TRAVEL_CLEARANCE)[2]
        self.puck_travel_height = puck.height + TRAVEL_CLEARANCE
        self.goal_xy = np.array(puck.goal_xy)
        self.hole_half_width = layout.hole_half_width
        #: The fixed holes' columns: axis x, y and the height [m] their fine region ends.
        self._fine_columns = [
            (float(h.xy[0]), float(h.xy[1]), float(layout.at(h.xy, h.height + FINE_HEIGHT)[2]))
            for h in (start, finish)
        ]
        self._puck_fine_height = puck.height + FINE_HEIGHT

    def is_fine(
        self, peg_tip: np.ndarray, puck: np.ndarray | None = None, sliding: bool = False
    ) -> bool:
        """True during a peg-in-hole operation (the paper's Fig. 6): the peg tip within
        ``FINE_RADIUS`` of the start hole's, the finish hole's or the puck hole's axis and
        below ``FINE_HEIGHT`` above that hole's rim, where the peg is lifted out of a hole
        or lowered into one. The transfers between holes (above that height, or away
        from the axes) and the slide are gross: while ``sliding`` (the peg pushing the
        puck) the puck's column is not fine.

        Args:
            peg_tip: [m], (3,). puck: the puck's base centre [m], (3,), where it is now;
                its start when omitted.
        """
        x, y, z = (float(v) for v in peg_tip[:3])
        r2 = FINE_RADIUS * FINE_RADIUS
        for cx, cy, top in self._fine_columns:
            if z < top and (x - cx) ** 2 + (y - cy) ** 2 < r2:
                return True
        if sliding:
            return False
        if puck is None:
            cx, cy = self.layout.puck.start_xy
            base_z = self.layout.table_height
        else:
            cx, cy, base_z = (float(v) for v in puck[:3])
        return z < base_z + self._puck_fine_height and (x - cx) ** 2 + (y - cy) ** 2 < r2

    def peg_above(self, view: TaskView, z: float) -> bool:
        """The peg tip is above height ``z``."""
        return bool(view.peg_tip[2] > z)

    def peg_over(self, view: TaskView, xy: np.ndarray, tolerance: float) -> bool:
        """The peg tip is within ``tolerance`` [m] of ``xy`` horizontally."""
        return horizontal_distance(view.peg_tip, xy) < tolerance

    def peg_in_puck(self, view: TaskView) -> bool:
        """The peg is down in the puck's hole (below its top, inside its walls)."""
        inside = horizontal_distance(view.peg_tip, view.puck) < self.hole_half_width + 0.004
        return bool(inside and view.peg_tip[2] < view.puck[2] + self.layout.puck.height)

    def puck_at_goal(self, view: TaskView, fraction: float = 1.0) -> bool:
        """The puck's centre is within ``fraction`` of the goal tolerance of its goal."""
        tolerance = fraction * self.layout.puck.goal_tolerance
        return horizontal_distance(view.puck, self.goal_xy) < tolerance

    def peg_at_finish_bottom(self, view: TaskView) -> bool:
        """The trial's end: the peg tip at the bottom of the finish hole."""
        inside = self.peg_over(view, self.finish_bottom[:2], self.hole_half_width)
        return bool(inside and view.peg_tip[2] - self.finish_bottom[2] < BOTTOM_TOLERANCE)
