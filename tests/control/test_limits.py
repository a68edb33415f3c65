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


def test_each_robot_type_has_franka_s_documented_joint_limits():
    from haptwin.control.limits import JointLimits

    panda, fr3 = JointLimits.of("panda"), JointLimits.of("fr3")
    # the Panda's documented limits are its URDF's (our model's)
    np.testing.assert_allclose(panda.lower_array, ArmModel().q_lower, atol=1e-4)
    np.testing.assert_allclose(panda.upper_array, ArmModel().q_upper, atol=1e-4)
    # the FR3's wrist joint 6 range is shifted: [0.5445, 4.5169] against [-0.0175, 3.7525]
    assert (fr3.lower[5], fr3.upper[5]) == (0.5445, 4.5169)
    assert (fr3.lower[3], fr3.upper[3]) == (-3.0421, -0.1518)
    with pytest.raises(ConfigError, match="no joint limits for robot 'ur5'"):
        JointLimits.of("ur5")


def test_a_pose_near_a_limit_is_named_by_joint_and_robot():
    from haptwin.control.limits import JointLimits

    fr3 = JointLimits.of("fr3")
    q = np.array([0.0, 0.0, 0.0, -2.0, 0.0, 0.3, 0.0])  # q6 = 0.3: a Panda's, not an FR3's
    assert JointLimits.of("panda").outside(q, 0.05) == ""
    assert fr3.outside(q, 0.05) == "joint 6 at 0.3000 rad is past the FR3's limit 0.5445 rad"
    q[5] = 0.58  # inside, but within 0.05 rad of 0.5445
    assert "within 0.050 rad of the FR3's limit 0.5445" in fr3.outside(q, 0.05)
    with pytest.raises(ConfigError, match="neutral pose.*joint 6"):
        fr3.check_pose(q, 0.05, "neutral pose")


def test_the_model_takes_the_robot_s_limits_and_its_ik_keeps_to_them():
    from haptwin.control.arm.ik import ik_step
    from haptwin.control.limits import JointLimits

    model = ArmModel()
    JointLimits.of("fr3").apply_to(model)
    assert model.q_lower[5] == 0.5445 and model.q_upper[5] == 4.5169
    q0 = np.array([0.0, 0.0, 0.0, -2.0, 0.0, 0.6, 0.0])
    target_q = q0.copy()
    target_q[5] = 0.0  # a target only a Panda reaches
    import pinocchio as pin

    pos, rot = model.ee_pose(target_q)
    q = q0
    for _ in range(50):
        q, _, _ = ik_step(model, q, pin.SE3(rot, pos))
    assert q[5] >= 0.5445
