import dataclasses
import math

import numpy as np
import pytest

from haptwin.sim.path_planner import NoPath, plan_puck_path
from haptwin.task.layout import ObstacleConfig, TaskLayout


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
        ObstacleConfig(f"w{i}", (x, 0.0), radius=0.03)  # spaced 0.06 m: touching, no gap
        for i, x in enumerate(np.arange(0.31, 0.70, 0.06))
    )
    blocked = dataclasses.replace(layout, obstacles=wall)
    with pytest.raises(NoPath):
        plan_puck_path(blocked, layout.puck.start_xy, layout.puck.goal_xy)


@pytest.mark.parametrize("margin", [-0.01, 0.0, 0.015])
def test_the_participants_margin_sets_how_close_the_puck_passes(margin):
    layout = TaskLayout()
    path = plan_puck_path(layout, layout.puck.start_xy, layout.puck.goal_xy, margin=margin)
    keep_out = 0.02 + math.sqrt(2) * layout.puck.half_width + margin  # radius + half diagonal
    assert keep_out <= clearance(path, layout) < keep_out + 0.01  # hugs it, to the grid


def test_close_passers_come_within_the_fixtures_reach_and_far_ones_do_not():
    layout, reach = TaskLayout(), 0.07  # d of eq. 1 from an obstacle's axis
    close = plan_puck_path(layout, layout.puck.start_xy, layout.puck.goal_xy, margin=-0.01)
    far = plan_puck_path(layout, layout.puck.start_xy, layout.puck.goal_xy, margin=0.015)
    assert clearance(close, layout) < reach  # 0.0595 m keep-out: the field acts
    assert clearance(far, layout) > reach  # 0.0845 m: it never does
