import numpy as np

from haptwin.sim.layout import TaskLayout
from haptwin.sim.participant import Participant
from haptwin.sim.task_plan import Segment, TaskGeometry, TaskView


def test_fine_regions_are_the_discs_around_holes_and_puck_ends():
    layout = TaskLayout()
    g = TaskGeometry(layout)
    for xy in (
        layout.start_hole.xy,
        layout.finish_hole.xy,
        layout.puck.start_xy,
        layout.puck.goal_xy,
    ):
        assert g.is_fine(layout.at(xy, 0.05))
        assert g.is_fine(layout.at((xy[0] + 0.049, xy[1]), 0.0))
    assert not g.is_fine(layout.at((0.62, 0.0), 0.0))  # mid-slide: gross
    assert not g.is_fine(layout.at((0.55, -0.23), 0.0))  # between hole and puck: gross


def test_segments_run_in_the_papers_order():
    assert [s.label for s in Segment] == [
        "lift_start",
        "to_puck",
        "insert_puck",
        "slide",
        "lift_puck",
        "to_finish",
        "insert_finish",
        "done",
    ]


def test_sub_goals_are_judged_on_positions():
    layout = TaskLayout()
    g = TaskGeometry(layout)
    puck = layout.at(layout.puck.start_xy)
    bottom = layout.at(layout.puck.start_xy, layout.puck.bottom_z)
    view = TaskView(peg_tip=bottom + [0, 0, 0.001], puck=puck, puck_bottom=bottom)
    assert g.peg_in_puck(view)
    lifted = TaskView(peg_tip=bottom + [0, 0, 0.05], puck=puck, puck_bottom=bottom)
    assert not g.peg_in_puck(lifted)
    finish = TaskView(peg_tip=g.finish_bottom + [0.001, 0, 0.001], puck=puck, puck_bottom=bottom)
    assert g.peg_at_finish_bottom(finish)
    assert not g.peg_at_finish_bottom(TaskView(g.finish_bottom + [0, 0, 0.01], puck, bottom))


def test_participants_are_seeded_and_differ():
    a, b = Participant.draw(3), Participant.draw(3)
    assert a == b
    people = [Participant.draw(s) for s in range(10)]
    assert len({p.stiffness for p in people}) == 10
    assert all(100 <= p.stiffness <= 1000 for p in people)
    assert np.std([p.speed for p in people]) > 0.05
