"""Each compiled kernel equals the pure numpy function it stands in for (issue 18's rule:
the laws stay readable, a compiled twin only where a profile shows overhead)."""

import numpy as np
import pytest

from haptwin.control.config import KalmanNoise
from haptwin.control.laws import kernels
from haptwin.control.laws.master_cap import (
    _REGULARISATION,
    MasterCap,
    cap_master_torque,
    cap_scale_reference,
    handle_force,
)
from haptwin.control.laws.slave_saturation import SaturationConfig, bounds_reference
from haptwin.control.laws.torque_filter import TorqueKalmanFilter
from haptwin.control.limits import (
    TorqueLimits,
    clamp_and_rate_limit,
    clamp_and_rate_limit_reference,
)
from haptwin.control.model import ArmModel

RNG_SEED = 18
CAP = np.asarray(MasterCap().tau_max)


@pytest.fixture(scope="module")
def jacobians() -> list[np.ndarray]:
    """The handle Jacobians of 40 random poses within the Panda's joint limits, and a
    singular one (the arm stretched, joints 2 and 4 aligned), and random matrices."""
    rng = np.random.default_rng(RNG_SEED)
    model = ArmModel()
    low = np.array([-2.8, -1.7, -2.8, -3.0, -2.8, 0.0, -2.8])
    high = np.array([2.8, 1.7, 2.8, -0.1, 2.8, 3.7, 2.8])
    out = [model.jacobian(rng.uniform(low, high)) for _ in range(40)]
    out.append(model.jacobian(np.array([0.0, 0.0, 0.0, -0.0698, 0.0, 0.0, 0.0])))
    out += [rng.standard_normal((6, 7)) for _ in range(10)]
    return out


def test_the_compiled_master_cap_equals_the_pure_one(jacobians):
    rng = np.random.default_rng(RNG_SEED)
    bites = {"none": 0, "joint": 0, "force": 0}
    for jacobian in jacobians:
        for size in (0.1, 3.0, 15.0, 60.0):  # from a cap that does not bite to one that does
            tau = rng.standard_normal(7) * size
            for force_max in (5.0, 40.0):
                pure = cap_scale_reference(tau, jacobian, CAP, force_max)
                fast = kernels.cap_scale(tau, jacobian, CAP, force_max, _REGULARISATION)
                assert fast == pytest.approx(pure, rel=1e-9, abs=1e-12)
                joint = float(np.min(np.minimum(1.0, CAP / np.abs(tau))))
                bites["none" if pure == 1.0 else "joint" if pure == joint else "force"] += 1
    assert min(bites.values()) > 20, bites  # every branch of the law was compared


def test_the_compiled_master_cap_agrees_at_the_edges():
    j = np.hstack([np.eye(6), np.zeros((6, 1))])
    cases = [
        (np.full(7, np.nan), j),  # passes unchanged, for the safety stage to latch
        (np.array([np.inf, 0, 0, 0, 0, 0, 0.0]), j),
        (np.zeros(7), j),  # nothing to cap
        (np.ones(7), np.full((6, 7), np.nan)),  # a broken Jacobian: render nothing
        (np.ones(7), np.zeros((6, 7))),  # no lever at all: no handle force
        (np.array([0, 0, 0, 0, 0, 0, 9.0]), j),  # a joint the handle force does not see
        (np.array([30.0, 0, 0, 25.0, 0, 0, 0]), j),  # both bounds bite
    ]
    for tau, jacobian in cases:
        pure = cap_scale_reference(tau, jacobian, CAP, 20.0)
        fast = kernels.cap_scale(tau, jacobian, CAP, 20.0, _REGULARISATION)
        assert fast == pytest.approx(pure, rel=1e-12, abs=0.0), (tau, jacobian)
    capped, scale = cap_master_torque(np.array([30.0, 0, 0, 25.0, 0, 0, 0]), j, CAP, 20.0)
    assert scale == pytest.approx(20.0 / 30.0) and capped[0] == pytest.approx(20.0)


def test_the_compiled_clamp_and_rate_limit_equals_the_pure_one():
    rng = np.random.default_rng(RNG_SEED)
    limits = TorqueLimits()
    top, low = limits.tau_max_array, limits.tau_min_array
    step = limits.max_step(0.001)
    last = np.zeros(7)
    for _ in range(500):
        tau = rng.standard_normal(7) * rng.choice([0.5, 5.0, 200.0])
        if rng.random() < 0.05:
            tau[rng.integers(7)] = rng.choice([np.nan, np.inf, -np.inf])
        pure = clamp_and_rate_limit_reference(tau, last, top, step, low)
        fast = clamp_and_rate_limit(tau, last, top, step, low)
        np.testing.assert_array_equal(fast, pure)  # NaN where the pure one has NaN
        np.testing.assert_array_equal(clamp_and_rate_limit(tau, last, top, step), pure)
        if np.all(np.isfinite(pure)):
            last = pure


def test_the_compiled_kalman_step_equals_the_matrix_products():
    rng = np.random.default_rng(RNG_SEED)
    kf = TorqueKalmanFilter(KalmanNoise(), 0.001)
    x = np.zeros(14)
    for _ in range(300):
        z = rng.standard_normal(7) * 3.0
        x = kf._a @ x + kf.gain @ z
        np.testing.assert_allclose(kf.update(z), x[:7], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kf.state, x, rtol=1e-12, atol=1e-12)


def test_the_compiled_joint_check_equals_the_pure_one():
    rng = np.random.default_rng(RNG_SEED)
    lo, hi = -np.ones(7), np.ones(7)
    cases = [rng.uniform(-1.2, 1.2, 7) for _ in range(200)]
    edge = np.zeros(7)
    for value in (1.0, -1.0, 1.0 + 1e-12, np.nan, np.inf, -np.inf):
        q = edge.copy()
        q[3] = value
        cases.append(q)
    for q in cases:
        assert kernels.inside(q, lo, hi) == bool(np.all((lo <= q) & (q <= hi))), q


def test_the_compiled_handle_force_equals_the_least_squares_solve(jacobians):
    rng = np.random.default_rng(RNG_SEED)
    for jacobian in jacobians:
        for size in (0.0, 0.1, 5.0, 80.0):
            tau = rng.standard_normal(7) * size
            pure = float(np.linalg.norm(handle_force(tau, jacobian)))
            fast = kernels.handle_force_norm(tau, jacobian, _REGULARISATION)
            assert fast == pytest.approx(pure, rel=1e-9, abs=1e-9), (tau, jacobian)
    # a system with no lever at all is singular without the regularisation: inf, not a raise
    assert kernels.handle_force_norm(np.ones(7), np.zeros((6, 7)), 0.0) == np.inf


def test_the_compiled_slave_bounds_equal_the_pure_ones():
    rng = np.random.default_rng(RNG_SEED)
    config = SaturationConfig()
    c = config
    limits = np.array([c.dq_max_lower, c.dq_max_upper, c.ddq_max_lower, c.ddq_max_upper])
    bits_seen = set()
    out = np.zeros((2, 7))
    for _ in range(400):
        q_ref = rng.uniform(-2, 2, 7)
        q_master = q_ref + rng.standard_normal(7) * rng.choice([1e-3, 0.1, 0.5])
        dq_master = rng.standard_normal(7) * rng.choice([0.1, 1.0, 3.0])
        packet_dq = dq_master + rng.standard_normal(7) * rng.choice([1e-4, 1e-2])
        h, new = float(rng.choice([0.001, 0.004])), bool(rng.integers(2))
        dq_max, ddq_max, bits = bounds_reference(
            q_ref, q_master, dq_master, packet_dq, h, new, config
        )
        fast = kernels.slave_bounds(
            out,
            h,
            new,
            q_ref,
            q_master,
            dq_master,
            packet_dq,
            limits,
            c.ramp_shift,
            c.ramp_increase,
        )
        assert fast == bits
        np.testing.assert_allclose(out[0], dq_max, rtol=1e-12)
        np.testing.assert_allclose(out[1], ddq_max, rtol=1e-12)
        bits_seen.add(bits)
    assert bits_seen == {0, 1, 2, 3}  # no breach, either breach and both were compared


def test_each_kernel_is_compiled_for_one_signature_at_import():
    """No call in the loop waits for a compiler: the signatures are fixed, and a call with
    the loop's argument types (views, read-only cached gains) adds none."""
    every = (kernels.cap_scale, kernels.clamp_and_rate_limit, kernels.affine_update)
    for kernel in (*every, kernels.inside, kernels.handle_force_norm, kernels.slave_bounds):
        assert len(kernel.signatures) == 1
    view = np.zeros((2, 7))[0]
    frozen = np.ones(7)
    frozen.flags.writeable = False
    kernels.clamp_and_rate_limit(view, frozen, frozen, 1.0, -frozen)
    assert len(kernels.clamp_and_rate_limit.signatures) == 1
