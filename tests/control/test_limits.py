import numpy as np
import pytest

from haptwin.control.limits import TorqueLimits, clamp_and_rate_limit
from haptwin.control.model import ArmModel
from haptwin.errors import ConfigError

LIMITS = TorqueLimits()


def test_franka_torque_limits_are_the_urdf_effort_limits():
    np.testing.assert_array_equal(LIMITS.tau_max_array, ArmModel().tau_limit)
    np.testing.assert_array_equal(LIMITS.tau_max_array, [87, 87, 87, 87, 12, 12, 12])
    assert LIMITS.rate_max == 1000.0


def test_clamp_then_rate_limit_at_the_bounds():
    last = np.array([86.5, -86.5, 0.0, 10.0, 11.9, -11.0, 0.0])
    tau = np.array([200.0, -200.0, 0.4, 10.0 - 5.0, 13.0, -11.0 - 1.0, 1.0])
    out = clamp_and_rate_limit(tau, last, LIMITS.tau_max_array, LIMITS.max_step(0.001))
    # Joint by joint: clamped to 87 then within 1 N·m of last; -87; under the rate step;
    # a drop of 5 limited to 1; clamped to 12; a change of exactly 1 passes; exactly 1 passes.
    np.testing.assert_allclose(out, [87.0, -87.0, 0.4, 9.0, 12.0, -12.0, 1.0])


def test_rate_step_scales_with_dt():
    out = clamp_and_rate_limit(
        np.full(7, 10.0), np.zeros(7), LIMITS.tau_max_array, LIMITS.max_step(0.002)
    )
    np.testing.assert_allclose(out, np.full(7, 2.0))


def test_result_never_leaves_the_limits_even_from_a_ramp():
    tau_last = np.zeros(7)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        tau_last = clamp_and_rate_limit(
            rng.uniform(-500, 500, 7), tau_last, LIMITS.tau_max_array, LIMITS.max_step(0.001)
        )
        assert np.all(np.abs(tau_last) <= LIMITS.tau_max_array)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"tau_max": (1.0,) * 6}, "tau_max"),
        ({"tau_max": (-1.0,) * 7}, "tau_max"),
        ({"rate_max": float("nan")}, "rate_max"),
        ({"rate_max": 0.0}, "rate_max"),
    ],
)
def test_bad_limits_are_rejected(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        TorqueLimits(**kwargs)
