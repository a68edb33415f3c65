import numpy as np
import pytest

from haptwin.control.laws.fixtures import fixture_torque, repulsive_force
from haptwin.control.model import ArmModel


def test_eq1_two_obstacles_inside_d_and_one_outside():
    x_r = np.array([0.5, 0.0, 0.1])
    obstacles = np.array(
        [
            [0.45, 0.0, 0.03],  # 5 cm behind in x, centre 7 cm lower: axis inside d
            [0.5, -0.04, 0.5],  # 4 cm to the side in y, centre 40 cm higher: inside d
            [0.5, 0.2, 0.1],  # 20 cm away: outside d
        ]
    )
    f = repulsive_force(x_r, obstacles, gain=4.0, distance=0.07)
    # Sum of the table-plane offsets of the active ones: (0.05, 0) + (0, 0.04) = (0.05, 0.04).
    direction = np.array([0.05, 0.04, 0.0]) / np.hypot(0.05, 0.04)
    np.testing.assert_allclose(f, 4.0 * direction)
    assert np.linalg.norm(f) == pytest.approx(4.0)


def test_the_field_acts_from_the_obstacle_axis_parallel_to_the_table():
    # The peg 10 cm above an obstacle's centre and 6 cm beside its axis: 11.7 cm from the
    # centre (outside d) but 6 cm from the axis (inside): pushed straight sideways.
    x_r = np.array([0.5, 0.0, 0.1])
    f = repulsive_force(x_r, np.array([[0.44, 0.0, 0.0]]), 4.0, 0.07)
    np.testing.assert_allclose(f, [4.0, 0.0, 0.0])
    # Offset (0.04, -0.03) from the axis, 5 cm: 4 N · (0.8, -0.6), nothing downward although
    # the centre is 10 cm below the peg.
    f = repulsive_force(x_r, np.array([[0.46, 0.03, 0.0]]), 4.0, 0.07)
    np.testing.assert_allclose(f, [3.2, -2.4, 0.0])
    # On the axis itself there is no direction to push.
    assert not repulsive_force(x_r, np.array([[0.5, 0.0, -0.2]]), 4.0, 0.07).any()


def test_no_obstacle_in_reach_no_force():
    x_r = np.array([0.5, 0.0, 0.1])
    assert not repulsive_force(x_r, np.array([[0.7, 0.0, 0.1]]), 4.0, 0.07).any()
    assert not repulsive_force(x_r, np.zeros((0, 3)), 4.0, 0.07).any()
    # Exactly at distance d counts as outside (strict inequality of eq. 1).
    assert not repulsive_force(x_r, np.array([[0.75, 0.0, 0.1]]), 4.0, 0.25).any()


def test_cancelling_pulls_give_no_force_rather_than_a_random_direction():
    x_r = np.array([0.5, 0.0, 0.1])
    both_sides = np.array([[0.45, 0.0, 0.1], [0.55, 0.0, 0.1]])
    assert not repulsive_force(x_r, both_sides, 4.0, 0.07).any()


def test_fixture_torque_is_the_jacobian_transpose_of_the_force():
    model = ArmModel(tool_offset=0.09)
    q = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
    jac = model.jacobian(q)
    f = np.array([1.0, -2.0, 3.0])
    tau = fixture_torque(jac, f)
    np.testing.assert_allclose(tau, jac[:3].T @ f)
    # Virtual work: the torque does on dq what the force does on the end-effector velocity.
    dq = np.linspace(-0.3, 0.3, 7)
    assert tau @ dq == pytest.approx(f @ (jac[:3] @ dq))
