"""The operator's intended contact forces: the hand aims f / K past the surface."""

import math

import numpy as np
import pytest

from haptwin.control.model import ArmModel
from haptwin.sim.operator import CORRECTION_GAIN, CORRECTION_MAX, SimulatedOperator, correction_gain
from haptwin.sim.participant import Participant
from haptwin.task.layout import TaskLayout
from haptwin.task.plan import Segment, TaskGeometry, TaskView


@pytest.fixture(scope="module")
def operator():
    person = Participant(
        stiffness=500.0, press_force=6.0, slide_press=3.0, wall_force=1.0, lean_angle=math.pi / 2
    )
    rng = np.random.default_rng(0)
    return SimulatedOperator(person, TaskGeometry(TaskLayout()), ArmModel(), 0.001, rng)


def test_the_hand_aims_past_a_holes_bottom_by_its_press_over_its_stiffness(operator):
    operator.segment = Segment.INSERT_PUCK
    # 6 N / 500 N/m = 12 mm below the bottom; no lean before the peg is in the hole.
    assert operator._push_target(inside=False) == pytest.approx((0.0, 0.0, -0.012))
    # Inside: toward +y (the lean's direction) by the 2 mm clearance plus 1 N / 500 N/m.
    assert operator._push_target(inside=True) == pytest.approx((0.0, 0.004, -0.012))
    operator.segment = Segment.INSERT_FINISH
    assert operator._push_target(inside=True) == pytest.approx((0.0, 0.004, -0.012))


def test_sliding_it_presses_on_the_pucks_floor_and_elsewhere_not_at_all(operator):
    operator.segment = Segment.SLIDE
    operator._on_floor = False  # the peg not yet down: no press into thin air
    assert operator._push_target(inside=False) == (0.0, 0.0, 0.0)
    operator._on_floor = True
    assert operator._push_target(inside=False) == pytest.approx((0.0, 0.0, -0.006))  # 3/500
    for segment in (Segment.LIFT_START, Segment.TO_PUCK, Segment.LIFT_PUCK, Segment.TO_FINISH):
        operator.segment = segment
        assert operator._push_target(inside=False) == (0.0, 0.0, 0.0)


def view(tip_z, floor_z=0.0):
    return TaskView(
        peg_tip=np.array([0.0, 0.0, tip_z]),
        puck=np.zeros(3),
        puck_bottom=np.array([0.0, 0.0, floor_z]),
    )


def test_sliding_the_hand_lowers_the_peg_until_it_is_on_the_floor_and_never_lifts_it(operator):
    operator._on_floor = False
    # 5 mm above the floor: lowered by k_c · gap · dt = 1.5 · 0.005 · 0.001 = 7.5 µm.
    assert operator._floor_correction(-0.001, view(0.005)) == pytest.approx(-0.0010075)
    assert operator._on_floor is False
    # A tenth of a millimetre above: lowered as if 2 mm (FLOOR_SEEN), 3 µm per tick.
    assert operator._floor_correction(0.0, view(0.0001)) == pytest.approx(-0.000003)
    # Down (pressed 0.1 mm into the soft contact): held, no leak, no pull upward.
    assert operator._floor_correction(-0.004, view(-0.0001)) == -0.004
    assert operator._on_floor is True
    assert operator._floor_correction(-0.0399999, view(0.01)) == -CORRECTION_MAX


def test_down_a_hole_the_hand_keeps_pushing_until_the_peg_is_at_the_bottom(operator):
    operator.segment = Segment.INSERT_FINISH
    bottom = float(operator.geometry.finish_bottom[2])
    # Stopped 6 mm above the bottom with the plan at it: lowered by 1.5 · 0.006 · 0.001.
    assert operator._bottom_correction(-0.002, bottom, view(bottom + 0.006)) == pytest.approx(
        -0.002009
    )
    # The plan still above the tip (the peg keeps up): held, neither raised nor leaked.
    assert operator._bottom_correction(-0.002, bottom + 0.01, view(bottom + 0.006)) == -0.002
    # Within BOTTOM_TOLERANCE (2 mm) of the bottom: held.
    assert operator._bottom_correction(-0.002, bottom, view(bottom + 0.0015)) == -0.002
    assert operator._bottom_correction(-0.0399999, bottom, view(bottom + 0.03)) == -CORRECTION_MAX
    # The puck's hole: its bottom comes from the view, where the puck is.
    operator.segment = Segment.INSERT_PUCK
    assert operator._bottom_correction(0.0, 0.05, view(0.054, floor_z=0.05)) == pytest.approx(
        -0.000006
    )
    assert operator._bottom_correction(0.0, 0.05, view(0.0515, floor_z=0.05)) == 0.0


@pytest.mark.parametrize(
    ("round_trip", "gain"),
    [(0.0, CORRECTION_GAIN), (0.2, CORRECTION_GAIN), (1.0, math.pi / 4), (2.0, math.pi / 8)],
)
def test_the_correction_crosses_over_lower_through_a_longer_round_trip(round_trip, gain):
    # k_c = min(1.5, (π/2 − π/4) / τ): the nominal gain up to τ ≈ 0.52 s
    assert correction_gain(round_trip) == pytest.approx(gain)


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_a_round_trip_that_is_no_time_is_refused(operator, bad):
    with pytest.raises(ValueError, match="round trip"):
        operator.set_round_trip(bad)
    assert operator.correction_gain == CORRECTION_GAIN
