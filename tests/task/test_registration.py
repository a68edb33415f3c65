"""Task registration: each part of the task placed at the measured peg tip."""

import json

import numpy as np
import pytest

from haptwin.errors import ConfigError
from haptwin.server import layout_store
from haptwin.task.layout import TaskLayout
from haptwin.task.registration import points_of, registered, with_points


def test_a_hole_is_placed_with_its_bottom_at_the_peg_tip():
    layout = TaskLayout()  # table at z = -0.10, blocks 6 cm high, holes 5 cm deep
    new = registered(layout, "finish_hole", np.array([0.52, 0.28, -0.07]))
    assert new.finish_hole.xy == (0.52, 0.28)
    # bottom at -0.07: 3 cm above the table, so the block is 3 + 5 = 8 cm high.
    assert new.finish_hole.height == pytest.approx(0.08)
    assert new.at(new.finish_hole.xy, new.finish_hole.bottom_z)[2] == pytest.approx(-0.07)
    assert new.start_hole == layout.start_hole and new.puck == layout.puck


def test_the_table_and_the_puck_are_placed_at_the_peg_tip():
    layout = TaskLayout()
    table = registered(layout, "table", np.array([0.4, 0.0, -0.12]))
    assert table.table_height == pytest.approx(-0.12)
    assert table.start_hole == layout.start_hole  # the blocks stand on the new table
    puck = registered(layout, "puck", np.array([0.58, -0.14, -0.08]))
    assert puck.puck.start_xy == (0.58, -0.14)
    # The goal keeps its offset from the start: (0, +0.32).
    assert puck.puck.goal_xy == pytest.approx((0.58, 0.18))


@pytest.mark.parametrize(
    ("point", "tip", "match"),
    [
        ("shelf", [0.5, 0.0, 0.0], "point"),
        ("start_hole", [0.5, float("nan"), 0.0], "finite"),
        ("start_hole", [0.5, -0.3, -0.11], "not above the table"),
        ("start_hole", [5.0, -0.3, -0.05], "start_hole"),  # off any table the layout allows
        ("table", [0.5, 0.0, 0.3], "table_height"),
    ],
)
def test_a_place_the_layout_refuses_is_an_error_naming_it(point, tip, match):
    with pytest.raises(ConfigError, match=match):
        registered(TaskLayout(), point, np.array(tip))


def test_registered_points_survive_the_data_folder(tmp_path):
    layout = registered(TaskLayout(), "start_hole", np.array([0.47, -0.28, -0.06]))
    path = layout_store.save(tmp_path, layout)
    back = layout_store.load(tmp_path, TaskLayout())
    saved = json.loads(path.read_text())
    assert saved.pop(layout_store.REGISTERED_KEY) == []  # no part named as registered
    assert back == layout and points_of(back) == saved
    layout_store.save(tmp_path, layout, "table")
    layout_store.save(tmp_path, layout, "start_hole")  # the earlier part is kept
    assert layout_store.registered_points(tmp_path) == ("table", "start_hole")
    # Nothing registered, or an unreadable file: the configuration's layout stands.
    assert layout_store.load(tmp_path / "none", TaskLayout()) == TaskLayout()
    path.write_text("{not json")
    assert layout_store.load(tmp_path, TaskLayout()) == TaskLayout()
    with pytest.raises(ConfigError, match="unusable"):
        with_points(TaskLayout(), {"table_height": -0.1})
