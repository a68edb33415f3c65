import dataclasses
import math

import numpy as np
import pytest

from haptwin.sim.layout import ObstacleConfig, TaskLayout
from haptwin.sim.path_planner import NoPath, plan_puck_path


def clearance(path, layout):
    """Smallest distance from any leg to any obstacle axis."""
    worst = math.inf
    for a, b in zip(path, path[1:], strict=False):
        for o in layout.obstacles:
            c = np.array(o.xy)
            t = np.clip((c - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
            worst = min(worst, float(np.linalg.norm(a + t * (b - a) - c)))
    return worst


def test_the_default_slalom_keeps_the_puck_clear_of_every_obstacle():
    layout = TaskLayout()
    path = plan_puck_path(layout, layout.puck.start_xy, layout.puck.goal_xy)
    np.testing.assert_allclose(path[0], layout.puck.start_xy)
    np.testing.assert_allclose(path[-1], layout.puck.goal_xy)
    puck_reach = math.sqrt(2) * layout.puck.half_width
    assert clearance(path, layout) >= 0.02 + puck_reach + 0.015 - 0.01  # grid resolution
    assert len(path) <= 10  # a few straight legs, not a staircase
    assert all(0.3 <= np.hypot(*p) <= 0.7 for p in path)  # reachable


def test_no_obstacle_in_the_way_gives_the_straight_line():
    layout = dataclasses.replace(TaskLayout(), obstacles=())
    path = plan_puck_path(layout, layout.puck.start_xy, layout.puck.goal_xy)
    assert len(path) == 2


def test_a_wall_of_obstacles_has_no_path():
    layout = TaskLayout()
    wall = tuple(
        ObstacleConfig(f"w{i}", (x, 0.0), radius=0.03)
        for i, x in enumerate(np.arange(0.31, 0.70, 0.05))
    )
    blocked = dataclasses.replace(layout, obstacles=wall)
    with pytest.raises(NoPath):
        plan_puck_path(blocked, layout.puck.start_xy, layout.puck.goal_xy)
