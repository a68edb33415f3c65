import numpy as np
import pytest

from haptwin.control.laws.squash import squash


def test_eq6_at_the_papers_points():
    tau = np.array([-2.0, -0.5, 0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(squash(tau), [-2.0, -0.125, 0.0, 0.125, 1.0, 2.0])


def test_continuous_at_the_threshold_and_monotonic():
    x = np.linspace(-3, 3, 6001)
    for theta in (0.5, 1.0, 2.0):
        y = squash(x, theta)
        assert np.all(np.diff(y) >= 0)
        assert np.max(np.abs(np.diff(y))) < 3.1 * (x[1] - x[0]) + 1e-12  # no jump anywhere
        np.testing.assert_allclose(squash(np.array([theta, -theta]), theta), [theta, -theta])


def test_threshold_scales_the_cubic_zone():
    assert squash(np.array([1.0]), 2.0)[0] == pytest.approx(2.0 * 0.5**3)
    np.testing.assert_array_equal(squash(np.array([0.3, -0.2]), 0.0), [0.3, -0.2])


def test_the_float_path_for_one_arm_equals_the_array_path_bit_for_bit():
    rng = np.random.default_rng(7)
    edges = np.array([1.0, -1.0, 0.0, -0.0, 0.5, -2.0, 1.0 - 1e-16])
    for theta in (1.0, 0.5, 2.0):
        rows = np.vstack([edges * max(theta, 1.0), rng.normal(0.0, 1.5, (300, 7))])
        whole = squash(rows, theta)  # 2-D: numpy's path
        for row, expected in zip(rows, whole, strict=True):
            np.testing.assert_array_equal(squash(row, theta), expected)  # 1-D: floats
