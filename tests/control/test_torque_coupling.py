import numpy as np

from haptwin.control.config import TorqueCouplingConfig
from haptwin.control.laws.squash import squash
from haptwin.control.laws.torque_coupling import torque_coupling_torque


def test_scaled_squashed_and_reversed_by_hand():
    cfg = TorqueCouplingConfig()
    k_tau = np.array(cfg.k_tau)  # [0.9, 0.9, 0.45, 0.9, 0.45, 0.9, 0.9]
    tau_f = np.array([2.0, -3.0, 4.0, 0.5, -0.5, 10.0, 1.0])
    tau = torque_coupling_torque(tau_f, k_tau, 1.0)
    expected = -np.array(
        [
            0.9 * 2.0,
            0.9 * -3.0,
            0.45 * 4.0,
            0.9 * 0.125,
            0.45 * -0.125,
            0.9 * 10.0,
            0.9 * 1.0,
        ]
    )
    np.testing.assert_allclose(tau, expected)


def test_the_master_resists_what_resists_the_slave():
    # A slave pushing +1.5 N·m on joint 1 into an obstacle sends the master -1.35 N·m.
    tau = torque_coupling_torque(np.array([1.5, 0, 0, 0, 0, 0, 0]), np.full(7, 0.9), 1.0)
    assert tau[0] < 0 and tau[0] == -0.9 * 1.5


def test_joint_by_joint_floats_equal_the_vector_law_bit_for_bit():
    rng = np.random.default_rng(3)
    k_tau = np.array(TorqueCouplingConfig().k_tau)
    edges = np.array([1.0, -1.0, 0.0, -0.0, 0.5, -2.0, 1.0 - 1e-16])
    for theta in (1.0, 0.5, 2.0, 0.0):
        for tau_f in [edges * max(theta, 1.0), *rng.normal(0.0, 1.5, (500, 7))]:
            expected = -k_tau * squash(tau_f, theta)
            np.testing.assert_array_equal(torque_coupling_torque(tau_f, k_tau, theta), expected)
