"""Where to slide the puck: a shortest path around the obstacles on the table plane.

The puck's centre moves in the reachable band of the table plane, from which every
obstacle is removed inflated by its radius plus the puck's half diagonal plus a margin.
The simulated operator passes its participant's own margin (``Participant.pass_margin``,
-1 to +1.5 cm): with the default obstacles (radius 0.02 m) and puck (half diagonal
0.0495 m) the peg then passes 0.0595-0.0845 m from an obstacle's axis, so that the
fixtures' field (d = 0.07 m) reaches some participants and not others. A negative margin
is a person turning the puck's flat side (0.035 m) to the post.
A* on a grid finds the shortest 8-connected path, then line-of-sight shortcutting
reduces it to a few straight legs, which the simulated operator follows like a person
steering around posts.
"""

from __future__ import annotations

import functools
import heapq
import math

import numpy as np

from haptwin.errors import HaptwinError
from haptwin.task.layout import REACH_MAX_M, REACH_MIN_M, TaskLayout


class NoPath(HaptwinError):
    """No obstacle-free path joins the puck's start and its goal."""


def _blocked(point: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> bool:
    if len(centres) == 0:
        return False
    return bool(np.any(np.hypot(*(centres - point).T) < radii))


def _segment_free(a: np.ndarray, b: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> bool:
    if len(centres) == 0:
        return True
    ab = b - a
    length2 = float(ab @ ab)
    t = np.clip(((centres - a) @ ab) / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(centres))
    closest = a + t[:, None] * ab
    return bool(np.all(np.hypot(*(centres - closest).T) >= radii))


def plan_puck_path(
    layout: TaskLayout,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    margin: float = 0.015,
    resolution: float = 0.01,
) -> list[np.ndarray]:
    """Waypoints (x, y) [m] from ``start_xy`` to ``goal_xy`` for the puck's centre.

    ``margin`` [m] is added to each obstacle's radius and the puck's half diagonal; a
    negative one lets the puck pass closer than its corner would allow.

    The first waypoint is the start and the last the goal. Raises ``NoPath`` if the
    obstacles wall the goal off within the table.
    """
    start, goal = np.asarray(start_xy, dtype=float), np.asarray(goal_xy, dtype=float)
    puck_reach = math.sqrt(2.0) * layout.puck.half_width
    centres = np.array([o.xy for o in layout.obstacles]).reshape(-1, 2)
    radii = np.array([o.radius + puck_reach + margin for o in layout.obstacles])
    if _segment_free(start, goal, centres, radii):
        return [start, goal]

    cx, cy = layout.table_center
    hx, hy = layout.table_half_size
    origin = np.array([cx - hx, cy - hy])
    shape = (int(2 * hx / resolution) + 1, int(2 * hy / resolution) + 1)

    def cell(p: np.ndarray) -> tuple[int, int]:
        i, j = np.round((p - origin) / resolution).astype(int)
        return int(np.clip(i, 0, shape[0] - 1)), int(np.clip(j, 0, shape[1] - 1))

    def point(c: tuple[int, int]) -> np.ndarray:
        return origin + resolution * np.array(c, dtype=float)

    xs = origin[0] + resolution * np.arange(shape[0])
    ys = origin[1] + resolution * np.arange(shape[1])
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    reach = np.hypot(gx, gy)
    free = (reach >= REACH_MIN_M) & (reach <= REACH_MAX_M)
    for (ox, oy), r in zip(centres, radii, strict=True):
        free &= np.hypot(gx - ox, gy - oy) >= r

    s, g = cell(start), cell(goal)
    free[s] = free[g] = True
    steps = [(di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
    best = {s: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    frontier = [(0.0, s)]
    while frontier:
        _, current = heapq.heappop(frontier)
        if current == g:
            break
        for di, dj, cost in steps:
            nxt = (current[0] + di, current[1] + dj)
            if not (0 <= nxt[0] < shape[0] and 0 <= nxt[1] < shape[1]) or not free[nxt]:
                continue
            new = best[current] + cost
            if new < best.get(nxt, math.inf):
                best[nxt] = new
                parent[nxt] = current
                heapq.heappush(frontier, (new + math.hypot(g[0] - nxt[0], g[1] - nxt[1]), nxt))
    if g not in parent:
        raise NoPath(f"no path for the puck from {start.round(3)} to {goal.round(3)}")

    cells = [g]
    while cells[-1] != s:
        cells.append(parent[cells[-1]])
    raw = [start] + [point(c) for c in reversed(cells[1:-1])] + [goal]
    # Line-of-sight shortcutting: keep a point only where the straight leg would hit.
    path = [raw[0]]
    i = 0
    while i < len(raw) - 1:
        j = len(raw) - 1
        while j > i + 1 and not _segment_free(raw[i], raw[j], centres, radii):
            j -= 1
        path.append(raw[j])
        i = j
    return path


def planned_puck_path(
    layout: TaskLayout, start_xy: np.ndarray, goal_xy: np.ndarray, margin: float = 0.015
) -> list[np.ndarray]:
    """``plan_puck_path``, remembered per layout, start, goal and margin: every trial
    starts from the same place, and planning took 2.4 ms of a trial start's rebuild,
    inside one tick. Each call gets its own copies of the waypoints."""
    start = tuple(float(v) for v in start_xy)
    goal = tuple(float(v) for v in goal_xy)
    return [p.copy() for p in _planned(layout, start, goal, float(margin))]


@functools.lru_cache(maxsize=64)
def _planned(
    layout: TaskLayout, start: tuple[float, ...], goal: tuple[float, ...], margin: float
) -> tuple[np.ndarray, ...]:
    return tuple(plan_puck_path(layout, np.array(start), np.array(goal), margin=margin))
