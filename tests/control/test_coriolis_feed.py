"""The drivers' Coriolis feed: added, bounded, mapped back."""

import numpy as np

from haptwin.control.drivers.coriolis import CoriolisFeed


def test_a_non_finite_model_answer_adds_nothing_and_an_unknown_tau_J_d_loses_c():
    feed = CoriolisFeed()
    assert np.array_equal(feed.observe([np.nan] * 7, np.zeros(7)), np.zeros(7))
    np.testing.assert_array_equal(feed.command(np.full(7, 0.3)), np.full(7, 0.3))
    # a tau_J_d none of our commands gave (the robot's own before control): less this c
    c = np.arange(7) * 0.1
    np.testing.assert_allclose(feed.observe(c, np.full(7, 5.0)), 5.0 - c)
    # the total stays within Franka's 87/12 N·m whatever c is
    feed.observe(np.full(7, 100.0), np.array([86.5, 0, 0, 0, 11.5, 0, 0]))
    total = feed.command(np.array([87.0, 0, 0, 0, 12.0, 0, 0]))
    assert total[0] == 87.0 and total[4] == 12.0
