"""Fig. 4: a wrench on the slave's end effector reaches the master as J_mᵀ f, between a Panda
master and a slave of other kinematics (the xArm7)."""

import numpy as np
import pytest

from haptwin.control.laws.task_space import (
    DAMPING_MAX,
    SINGULAR_EPSILON,
    damping_squared,
    mapped_torque,
    rotate_wrench,
    wrench_from_joint_torque,
)
from haptwin.control.model import ArmModel
from haptwin.control.urdf import XARM7
from haptwin.errors import ConfigError


@pytest.fixture(scope="module")
def arms() -> tuple[ArmModel, ArmModel]:
    return ArmModel(), ArmModel(robot=XARM7)


def _away_from_singularities(model: ArmModel, rng: np.random.Generator) -> np.ndarray:
    while True:
        q = rng.uniform(np.maximum(model.q_lower, -2.5), np.minimum(model.q_upper, 2.5))
        if np.linalg.svd(model.jacobian(q), compute_uv=False)[-1] > 2 * SINGULAR_EPSILON:
            return q


def test_a_known_wrench_on_the_xarm7_s_flange_gives_the_panda_master_j_transpose_f(arms):
    master, slave = arms
    rng = np.random.default_rng(4)
    for _ in range(20):
        q_s, q_m = _away_from_singularities(slave, rng), _away_from_singularities(master, rng)
        wrench = np.concatenate([rng.normal(0, 10, 3), rng.normal(0, 2, 3)])  # [N; N·m]
        tau_ext_s = slave.jacobian(q_s).T @ wrench
        tau_m = mapped_torque(slave.jacobian(q_s), tau_ext_s, master.jacobian(q_m))
        np.testing.assert_allclose(tau_m, master.jacobian(q_m).T @ wrench, atol=1e-6)


def test_the_base_to_base_rotation_turns_force_and_moment_alike(arms):
    master, slave = arms
    q_s, q_m = np.r_[0.3, 0.2, 0.0, 1.2, 0.0, 1.0, 0.0], np.r_[0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.8]
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° about z
    wrench = np.array([5.0, 0.0, -3.0, 0.0, 1.0, 0.0])
    tau_m = mapped_torque(slave.jacobian(q_s), slave.jacobian(q_s).T @ wrench,
                          master.jacobian(q_m), turn)  # fmt: skip
    expected = np.array([0.0, 5.0, -3.0, -1.0, 0.0, 0.0])
    np.testing.assert_allclose(rotate_wrench(turn, wrench), expected)
    np.testing.assert_allclose(tau_m, master.jacobian(q_m).T @ expected, atol=1e-6)


def test_a_torque_no_wrench_makes_is_left_out():
    """On a 7-joint arm one direction of joint torque moves no end-effector wrench (the
    null space of J): a push there reaches the master as nothing."""
    slave = ArmModel(robot=XARM7)
    q = np.r_[0.3, 0.2, 0.0, 1.2, 0.0, 1.0, 0.0]
    jac = slave.jacobian(q)
    null = np.linalg.svd(jac)[2][-1]  # J @ null = 0, so null ⟂ every Jᵀ f
    np.testing.assert_allclose(wrench_from_joint_torque(jac, 3.0 * null), 0.0, atol=1e-9)


def test_at_a_singularity_the_inverse_is_damped_and_stays_bounded():
    assert damping_squared(SINGULAR_EPSILON) == 0.0
    assert damping_squared(0.0) == pytest.approx(DAMPING_MAX**2)
    assert damping_squared(SINGULAR_EPSILON / 2) == pytest.approx(0.75 * DAMPING_MAX**2)
    slave = ArmModel(robot=XARM7)
    jac = slave.jacobian(np.zeros(7))  # stretched up: singular
    assert np.linalg.svd(jac, compute_uv=False)[-1] < 1e-9
    tau = np.full(7, 1.0)
    wrench = wrench_from_joint_torque(jac, tau)
    assert np.all(np.isfinite(wrench))
    # |(J Jᵀ + λ²)⁻¹ J τ| ≤ |τ| / (2 λ) for every singular value
    assert np.linalg.norm(wrench) <= np.linalg.norm(tau) / (2 * DAMPING_MAX) + 1e-9


def test_the_xarm7_model_is_read_from_its_urdf_and_a_six_joint_arm_is_refused():
    slave = ArmModel(robot=XARM7)
    assert slave.robot.name == "xarm7"
    np.testing.assert_allclose(slave.tau_limit, [50, 50, 30, 30, 30, 20, 20])
    # the xArm7's flange stands 0.206 m out and 0.1205 m up at zero, unlike the Panda's
    np.testing.assert_allclose(slave.ee_pose(np.zeros(7))[0], [0.206, 0.0, 0.1205], atol=1e-5)
    from dataclasses import replace

    six = replace(XARM7, name="six", arm_joints=XARM7.arm_joints[:6])
    with pytest.raises(ConfigError, match="7"):
        ArmModel(robot=six)
