"""The slave's saturated reference (``control.laws.slave_saturation``), by hand."""

import numpy as np
import pytest

from haptwin.control.laws.slave_saturation import (
    Saturation,
    SaturationConfig,
    SlaveReference,
    ramp,
    saturate_and_limit,
)
from haptwin.control.model import ArmModel
from haptwin.errors import ConfigError

Q = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
Z = np.zeros(7)
J = ArmModel().jacobian(Q)


def test_within_the_bounds_the_reference_is_the_master_s_own():
    ref = SlaveReference(SaturationConfig(), 0.001)
    dq = np.full(7, 0.5)
    for k in range(50):  # 0.5 rad/s, steady: nothing bounds it
        q_m = Q + dq * k * 1e-3
        q_ref, dq_ref = ref.step(Q, q_m, dq, k * 1e-3, Z, J)
        assert np.array_equal(q_ref, q_m) and np.array_equal(dq_ref, dq)
    assert ref.flags is Saturation.NONE and ref.count == 0
    q_ref, _ = ref.step(Q, q_m, dq, 49e-3, Z, J)  # a repeated packet: no acceleration
    assert ref.flags is Saturation.NONE and np.array_equal(q_ref, q_m)


def test_a_master_too_fast_saturates_the_velocity_and_its_change():
    ref = SlaveReference(SaturationConfig(), 0.001)
    ref.step(Q, Q, Z, 0.0, Z, J)
    fast = np.array([3.0, 0, 0, 0, 0, 0, 0])  # beyond joint 1's 2 rad/s, and at once
    q_ref, dq_ref = ref.step(Q, Q + fast * 1e-3, fast, 1e-3, Z, J)
    assert ref.flags == Saturation.VELOCITY | Saturation.ACCELERATION
    # one tick of 6 rad/s² from rest: 0.006 rad/s (near the master: the upper bounds)
    assert dq_ref[0] == pytest.approx(0.006, rel=1e-3) and q_ref[0] == pytest.approx(6e-6, rel=1e-3)
    for k in range(2, 2000):
        q_ref, dq_ref = ref.step(Q, Q + fast * k * 1e-3, fast, k * 1e-3, Z, J)
        assert abs(dq_ref[0]) <= 2.0 + 1e-12
    assert ref.count == 1999


def test_a_contact_force_beyond_the_limit_makes_the_reference_yield():
    cfg = SaturationConfig(contact_force_max=30.0)
    ref = SlaveReference(cfg, 0.001)
    ref.step(Q, Q, Z, 0.0, Z, J)
    f = np.array([0.0, 0.0, 60.0, 0.0, 0.0, 0.0])  # the table pushes up with 60 N
    tau_ext = J.T @ f
    q_m = Q + np.array([0, 0.001, 0, 0, 0, 0, 0])
    q = Q - 0.0005  # where the slave stands
    q_ref, dq_ref = ref.step(q, q_m, Z, 1e-3, tau_ext, J)
    assert ref.contact_force == pytest.approx(60.0, rel=1e-6)
    assert ref.flags & Saturation.CONTACT
    # drawn halfway (30 / 60) from the master's toward where the slave stands
    assert np.allclose(q_ref, q + 0.5 * (q_m - q))
    assert np.allclose(dq_ref, 0.0)


def test_the_bounds_ramp_down_when_the_slave_lags_far():
    lo, hi = np.array([0.8]), np.array([2.0])
    assert ramp(np.array([0.0]), lo, hi, 0.25, 20.0)[0] == pytest.approx(2.0, abs=1e-4)
    assert ramp(np.array([0.25]), lo, hi, 0.25, 20.0)[0] == pytest.approx(1.4)
    assert ramp(np.array([1.0]), lo, hi, 0.25, 20.0)[0] == pytest.approx(0.8, abs=1e-6)
    out = saturate_and_limit(
        np.array([5.0]), np.array([1.0]), np.array([2.0]), np.array([6.0]), 1e-3
    )
    assert out[0] == pytest.approx(1.006)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"contact_force_max": 0.0}, "contact_force_max"),
        ({"dq_max_upper": (2.0,) * 6}, "dq_max_upper"),
        ({"dq_max_lower": (3.0,) * 7}, "lower bound"),
        ({"drift_gain": (float("nan"),) * 7}, "drift_gain"),
    ],
)
def test_bad_saturation_bounds_are_refused_by_name(changes, match):
    with pytest.raises(ConfigError, match=match):
        SaturationConfig(**changes)
