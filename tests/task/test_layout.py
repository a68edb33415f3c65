import dataclasses

import pytest

from haptwin.control.payload import peg_payload
from haptwin.errors import ConfigError
from haptwin.task.layout import ObstacleConfig, PegConfig, PuckConfig, TaskLayout


def test_defaults_describe_the_papers_task():
    layout = TaskLayout()
    assert len(layout.obstacles) >= 3
    # The peg fits every hole with the configured clearance on each side.
    assert layout.hole_half_width == pytest.approx(layout.peg.radius + 0.002)
    # Obstacles stand between the puck's start and its goal (in y, the sliding direction).
    y0, y1 = sorted((layout.puck.start_xy[1], layout.puck.goal_xy[1]))
    assert all(y0 < o.xy[1] < y1 for o in layout.obstacles)


def test_peg_mass_is_its_volume_times_density():
    peg = PegConfig(radius=0.01, length=0.1, density=1000.0)
    assert peg_payload(peg).mass == pytest.approx(1000.0 * 3.141592653589793 * 0.01**2 * 0.1)
    assert peg.tip_offset == pytest.approx(0.1 - peg.grip_depth)


@pytest.mark.parametrize("xy", [(float("nan"), 0.0), (0.1, 0.0), (0.9, 0.0), (0.5,)])
def test_obstacle_outside_the_workspace_or_not_finite_is_rejected(xy):
    with pytest.raises(ConfigError, match="obstacles.bad.xy"):
        ObstacleConfig("bad", xy)


def test_obstacle_overlapping_a_hole_is_rejected():
    layout = TaskLayout()
    with pytest.raises(ConfigError, match="overlaps the start_hole"):
        dataclasses.replace(layout, obstacles=(ObstacleConfig("o", layout.start_hole.xy),))
    with pytest.raises(ConfigError, match="overlaps the puck start"):
        layout.check_obstacle(ObstacleConfig("o", layout.puck.start_xy))


def test_duplicate_obstacle_names_are_rejected():
    with pytest.raises(ConfigError, match="unique"):
        TaskLayout(obstacles=(ObstacleConfig("a", (0.5, 0.0)), ObstacleConfig("a", (0.6, 0.0))))


def test_clearance_that_leaves_no_wall_is_rejected():
    with pytest.raises(ConfigError, match="walls"):
        TaskLayout(puck=PuckConfig(half_width=0.014))
    with pytest.raises(ConfigError, match="hole_clearance"):
        TaskLayout(hole_clearance=-0.001)


def test_overlapping_obstacles_are_refused_naming_both_and_the_distances():
    # Axes 0.03 m apart, radii 0.02 + 0.02 m: the discs overlap by 0.01 m.
    a, b = ObstacleConfig("a", (0.50, 0.0)), ObstacleConfig("b", (0.53, 0.0))
    with pytest.raises(ConfigError) as refused:
        TaskLayout(obstacles=(a, b))
    assert str(refused.value) == (
        "obstacles.b: overlaps the obstacle a: their axes are 0.030 m apart, "
        "their radii need 0.040 m"
    )
    # A bigger radius closes a gap that was open: 0.05 m apart, 0.02 + 0.04 m needed.
    with pytest.raises(ConfigError, match="overlaps the obstacle a"):
        TaskLayout(obstacles=(a, ObstacleConfig("b", (0.55, 0.0), radius=0.04)))
    # Touching discs (0.60 - 0.56 rounds to just under 0.04) stand, and so do apart ones.
    touching = (ObstacleConfig("a", (0.56, 0.06)), ObstacleConfig("b", (0.60, 0.06)))
    assert TaskLayout(obstacles=touching).obstacles == touching


def test_overlapping_obstacles_are_refused_by_an_edit_and_the_layout_stays():
    from haptwin.task.layout_edit import AddObstacle, MoveObstacle, edited_layout

    layout = TaskLayout()  # obstacle_2 at (0.56, 0.06)
    with pytest.raises(ConfigError, match="obstacle_3: overlaps the obstacle obstacle_2"):
        edited_layout(layout, MoveObstacle("obstacle_3", 0.55, 0.04))
    with pytest.raises(ConfigError, match="post: overlaps the obstacle obstacle_2"):
        edited_layout(layout, AddObstacle("post", 0.59, 0.06))
    assert layout == TaskLayout()
