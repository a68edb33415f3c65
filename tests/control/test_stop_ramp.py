"""The damped-stop ramp's end (``control.arm.stop_ramp``): at rest, or bounded, and said."""

import numpy as np

from haptwin.control.arm.stop_ramp import (
    AT_REST,
    NOT_AT_REST,
    REST_SPEED,
    REST_WAIT_TICKS,
    RUNNING,
    STOP_TICKS,
    StopRamp,
    ramp_words,
)


def test_ramp_ends_at_rest_not_before_its_minimum_and_once_every_joint_is_slow():
    ramp = StopRamp(start=1000)
    still = np.zeros(7)
    assert not ramp.done(1000 + STOP_TICKS - 1, still, still)  # at rest, but too soon
    slow, fast = np.full(7, 0.5 * REST_SPEED), np.array([0, 0, 0, 0, 0, 0, 2 * REST_SPEED])
    assert not ramp.done(1000 + STOP_TICKS, slow, fast)  # one joint of one arm moves
    assert ramp.outcome == RUNNING and ramp.speed == 2 * REST_SPEED
    assert ramp.done(1000 + STOP_TICKS + 5, slow, -slow)
    assert (ramp.outcome, ramp.ticks, ramp.speed) == (AT_REST, STOP_TICKS + 5, 0.5 * REST_SPEED)
    assert "came to rest" in ramp_words(ramp.outcome, ramp.ticks, ramp.speed)


def test_ramp_ends_at_rest_or_after_its_bound_and_says_the_arms_still_moved():
    ramp = StopRamp(start=0)
    moving = np.full(7, 0.05)
    assert not ramp.done(STOP_TICKS + REST_WAIT_TICKS - 1, moving)
    assert ramp.done(STOP_TICKS + REST_WAIT_TICKS, moving)
    assert ramp.outcome == NOT_AT_REST
    words = ramp_words(ramp.outcome, ramp.ticks, ramp.speed)
    assert "still moving" in words and "0.0500 rad/s" in words
    assert ramp_words(RUNNING, 0, 0.0) == ""
