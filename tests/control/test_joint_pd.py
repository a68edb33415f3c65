import numpy as np

from haptwin.control.config import position_coupling_gains, slave_gains
from haptwin.control.laws.joint_pd import position_coupling_torque, slave_tracking_torque

# Distinct errors per joint so that every gain element shows in the result.
Q_M = np.array([0.1, -0.2, 0.3, -1.5, 0.05, 1.9, -0.4])
Q_S = np.array([0.0, -0.1, 0.1, -1.6, 0.15, 1.6, -0.9])
DQ_M = np.array([0.2, -0.1, 0.05, 0.3, -0.4, 0.6, 1.0])
DQ_S = np.array([0.1, 0.1, -0.05, 0.1, 0.2, -0.6, 0.5])


def test_slave_pd_with_the_papers_gains_by_hand():
    g = slave_gains()
    tau = slave_tracking_torque(Q_S, DQ_S, Q_M, DQ_M, np.array(g.kp), np.array(g.kd))
    # kp = [240,240,240,240,100,60,20], kd = [20,20,20,20,12,10,6]
    expected = [
        240 * 0.1 + 20 * 0.1,  # 26
        240 * -0.1 + 20 * -0.2,  # -28
        240 * 0.2 + 20 * 0.1,  # 50
        240 * 0.1 + 20 * 0.2,  # 28
        100 * -0.1 + 12 * -0.6,  # -17.2
        60 * 0.3 + 10 * 1.2,  # 30
        20 * 0.5 + 6 * 0.5,  # 13
    ]
    np.testing.assert_allclose(tau, expected)


def test_joint_angle_coupling_eq3_by_hand():
    g = position_coupling_gains()
    tau = position_coupling_torque(Q_M, DQ_M, Q_S, np.array(g.kp), np.array(g.kd))
    # kp = [120,120,120,120,20,20,4], kd = [7.5,7.5,7.5,7.5,2.25,2.25,0.75]
    expected = [
        120 * -0.1 - 7.5 * 0.2,  # -13.5
        120 * 0.1 - 7.5 * -0.1,  # 12.75
        120 * -0.2 - 7.5 * 0.05,  # -24.375
        120 * -0.1 - 7.5 * 0.3,  # -14.25
        20 * 0.1 - 2.25 * -0.4,  # 2.9
        20 * -0.3 - 2.25 * 0.6,  # -7.35
        4 * -0.5 - 0.75 * 1.0,  # -2.75
    ]
    np.testing.assert_allclose(tau, expected)


def test_master_at_the_slaves_pose_and_at_rest_feels_nothing():
    g = position_coupling_gains()
    assert not position_coupling_torque(Q_S, np.zeros(7), Q_S, np.array(g.kp), np.array(g.kd)).any()
