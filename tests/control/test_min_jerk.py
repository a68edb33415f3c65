import numpy as np
import pytest

from haptwin.control.laws.min_jerk import min_jerk, min_jerk_duration

A, B = np.array([0.0, 0.0, 0.0]), np.array([0.3, -0.1, 0.2])


def test_ends_midpoint_and_rest_at_both_ends():
    np.testing.assert_allclose(min_jerk(A, B, 2.0, 0.0), A)
    np.testing.assert_allclose(min_jerk(A, B, 2.0, 2.0), B)
    np.testing.assert_allclose(min_jerk(A, B, 2.0, 1.0), (A + B) / 2)  # symmetric profile
    eps = 1e-4
    for t in (0.0, 2.0 - eps):
        v = (min_jerk(A, B, 2.0, t + eps) - min_jerk(A, B, 2.0, t)) / eps
        assert np.linalg.norm(v) < 1e-6


def test_peak_speed_matches_the_duration_rule():
    duration = min_jerk_duration(0.3, 0.1)
    assert duration == pytest.approx(1.875 * 0.3 / 0.1)
    ts = np.linspace(0, duration, 20001)
    pos = np.array([min_jerk(A, np.array([0.3, 0, 0]), duration, t) for t in ts])
    speed = np.abs(np.diff(pos[:, 0])) / (ts[1] - ts[0])
    assert speed.max() == pytest.approx(0.1, rel=1e-3)
