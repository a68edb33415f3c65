import numpy as np
import pinocchio as pin
import pytest

from haptwin.control.model import ArmModel
from haptwin.control.payload import Payload
from haptwin.errors import ConfigError

PEG = Payload.solid_cylinder(0.01, 0.12, 2700.0, 0.03)


@pytest.fixture(scope="module")
def bare():
    return ArmModel(tool_offset=0.09)


@pytest.fixture(scope="module")
def loaded():
    return ArmModel(payload=PEG, tool_offset=0.09)


def random_q(model, rng):
    return rng.uniform(model.q_lower, model.q_upper)


def test_seven_dof_with_the_urdf_limits(bare):
    assert bare.dof == bare.model.nq == bare.model.nv == 7
    np.testing.assert_allclose(bare.q_upper[[0, 3, 5]], [2.8973, -0.0698, 3.7525])
    np.testing.assert_allclose(bare.dq_limit, [2.175] * 4 + [2.61] * 3)


def test_jacobian_matches_finite_differences_of_the_pose(bare, rng):
    for _ in range(5):
        q = random_q(bare, rng)
        jac = bare.jacobian(q)
        p0, r0 = bare.ee_pose(q)
        numeric = np.zeros((6, 7))
        eps = 1e-7
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = eps
            p1, r1 = bare.ee_pose(q + dq)
            numeric[:3, i] = (p1 - p0) / eps
            numeric[3:, i] = pin.log3(r1 @ r0.T) / eps  # world-aligned angular velocity
        np.testing.assert_allclose(jac, numeric, atol=1e-5)


def test_gravity_is_the_gradient_of_potential_energy(loaded, rng):
    q = random_q(loaded, rng)

    def potential(qq):
        pin.computePotentialEnergy(loaded.model, loaded.data, qq)
        return loaded.data.potential_energy

    eps = 1e-6
    numeric = np.array(
        [(potential(q + eps * e) - potential(q - eps * e)) / (2 * eps) for e in np.eye(7)]
    )
    np.testing.assert_allclose(loaded.gravity(q), numeric, atol=1e-6)


def test_payload_adds_its_weight_at_the_tool(bare, loaded, rng):
    q = random_q(bare, rng)
    extra = loaded.gravity(q) - bare.gravity(q)
    # The peg's weight acts at its centre, 0.03 m below the TCP: J_comᵀ (0, 0, m g).
    com_model = ArmModel(tool_offset=0.03)
    j_com = com_model.jacobian(q)[:3]
    np.testing.assert_allclose(extra, j_com.T @ np.array([0, 0, PEG.mass * 9.81]), atol=1e-9)
    assert loaded.total_mass == pytest.approx(bare.total_mass + PEG.mass)


def test_mass_matrix_is_symmetric_positive_definite_and_includes_armature(rng):
    plain, geared = ArmModel(), ArmModel(armature=0.1)
    q = random_q(plain, rng)
    m = plain.mass_matrix(q)
    np.testing.assert_allclose(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)
    np.testing.assert_allclose(geared.mass_matrix(q) - m, 0.1 * np.eye(7), atol=1e-12)


def test_tool_offset_moves_the_end_effector_along_the_tcp_z_axis(rng):
    tcp, tool = ArmModel(), ArmModel(tool_offset=0.09)
    q = random_q(tcp, rng)
    p_tcp, r_tcp = tcp.ee_pose(q)
    p_tool, r_tool = tool.ee_pose(q)
    np.testing.assert_allclose(p_tool, p_tcp + 0.09 * r_tcp[:, 2], atol=1e-12)
    np.testing.assert_allclose(r_tool, r_tcp)


@pytest.mark.parametrize("opening", [-0.01, 0.05])
def test_finger_opening_outside_the_stroke_is_rejected(opening):
    with pytest.raises(ConfigError, match="finger_opening"):
        ArmModel(finger_opening=opening)


def test_one_kinematics_pass_gives_the_same_jacobians_and_position(bare, rng):
    q = random_q(bare, rng)
    jac, jac_elbow, elbow = bare.ee_and_frame(q, "panda_link4")
    np.testing.assert_allclose(jac, bare.jacobian(q), atol=1e-12)
    np.testing.assert_allclose(jac_elbow, bare.frame_jacobian(q, "panda_link4"), atol=1e-12)
    np.testing.assert_allclose(elbow, bare.frame_position(q, "panda_link4"), atol=1e-12)


def test_gravity_is_recomputed_when_the_configuration_changes(loaded, rng):
    q1, q2 = random_q(loaded, rng), random_q(loaded, rng)
    g1 = loaded.gravity(q1)
    g1[:] = 99.0  # the caller's copy; the cache must not be affected
    np.testing.assert_allclose(
        loaded.gravity(q1),
        pin.computeGeneralizedGravity(loaded.model, loaded.model.createData(), q1),
    )
    assert not np.allclose(loaded.gravity(q2), loaded.gravity(q1))


def test_gravity_view_is_the_kept_result_read_only():
    model = ArmModel()
    q = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
    view = model.gravity_view(q)
    np.testing.assert_array_equal(view, model.gravity(q))
    assert not view.flags.writeable
    copy = model.gravity(q)
    copy += 1.0  # a copy may be changed; the kept result is not
    np.testing.assert_array_equal(model.gravity_view(q), view)
