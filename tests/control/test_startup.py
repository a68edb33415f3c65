import numpy as np
import pytest

from haptwin.control.arm.startup import MIN_MOVE_S, AlignReference, JointMove, hold_torque
from haptwin.errors import ConfigError

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])
Q1 = np.array([0.1, 0.4, -0.2, -1.9, 0.1, 2.4, 0.6])


def test_the_move_starts_and_ends_at_rest_and_peaks_at_the_speed():
    move = JointMove(Q0, Q1, speed=0.3)
    q, dq = move.reference(0.0)
    assert np.allclose(q, Q0) and np.allclose(dq, 0)
    q, dq = move.reference(move.duration)
    assert np.allclose(q, Q1) and np.allclose(dq, 0) and move.done(move.duration)
    t = np.linspace(0, move.duration, 2001)
    speeds = np.array([np.abs(move.reference(ti)[1]).max() for ti in t])
    assert speeds.max() == pytest.approx(0.3, rel=1e-3)
    # the velocity is the derivative of the position
    h = 1e-6
    mid = move.duration / 3
    fd = (move.reference(mid + h)[0] - move.reference(mid - h)[0]) / (2 * h)
    assert np.allclose(fd, move.reference(mid)[1], atol=1e-6)


def test_a_short_move_takes_the_minimum_time_and_bad_input_is_refused():
    assert JointMove(Q0, Q0 + 1e-4, speed=0.3).duration == MIN_MOVE_S
    with pytest.raises(ConfigError):
        JointMove(Q0, np.full(7, np.nan), speed=0.3)
    with pytest.raises(ConfigError):
        JointMove(Q0, Q1, speed=0.0)


def test_the_align_reference_walks_no_faster_than_its_speed_and_arrives():
    align = AlignReference(Q0, speed=0.1)
    previous = align.q.copy()
    for _ in range(20000):
        q = align.step(Q1, 0.001)
        assert np.max(np.abs(q - previous)) <= 0.1 * 0.001 + 1e-15
        previous = q.copy()
        if align.reached(Q1):
            break
    assert align.reached(Q1)
    expected_s = np.max(np.abs(Q1 - Q0)) / 0.1
    assert _ == pytest.approx(expected_s * 1000, abs=2)


def test_hold_torque_is_a_joint_pd():
    kp, kd = np.full(7, 100.0), np.full(7, 10.0)
    tau = hold_torque(Q0, np.full(7, 0.1), Q0 + 0.01, np.zeros(7), kp, kd)
    assert np.allclose(tau, 100 * 0.01 - 10 * 0.1)


def test_a_move_of_the_base_joint_lasts_long_enough_for_the_handle_speed_cap():
    from haptwin.control.arm.startup import handle_speed_duration
    from haptwin.control.model import ArmModel

    model = ArmModel()
    q0 = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    q1 = q0 + np.array([0.5, 0, 0, 0, 0, 0, 0])
    radius = float(np.hypot(*model.ee_pose(q0)[0][:2]))  # the handle's lever on joint 1
    # the handle circles the base at radius * 0.5 rad * ds/dt, peaking at 1.875 / T
    assert handle_speed_duration(model, q0, q1, 0.1) == pytest.approx(
        1.875 * radius * 0.5 / 0.1, rel=1e-9
    )
    move = JointMove(q0, q1, 0.2, handle_speed_duration(model, q0, q1, 0.1))
    assert move.duration == pytest.approx(1.875 * radius * 0.5 / 0.1)
    assert handle_speed_duration(model, q0, q0, 0.1) == 0.0


def test_a_push_is_a_torque_beyond_the_threshold_held_for_twenty_milliseconds():
    from haptwin.control.arm.startup import PUSH_S, PushWatch

    watch = PushWatch(np.array([8.0, 8, 8, 8, 3, 3, 3]))
    g = np.full(7, 1.0)
    tau_J = g + np.array([0, 0, 0, 8.5, 0, 0, 0])  # 8.5 N·m of external torque on joint 4
    ticks = [watch.pushed(tau_J - g, 0.001) for _ in range(round(PUSH_S / 0.001))]
    assert ticks[-1] and not any(ticks[:-1])
    assert watch.joint() == "joint 4: +8.5 N·m (threshold 8.0)"
    under = g + np.array([7.9, 7.9, 7.9, 7.9, 2.9, 2.9, 2.9])
    assert not watch.pushed(under - g, 0.001)  # under every threshold: the count restarts
    assert not watch.pushed(tau_J - g, 0.001)
    assert watch.pushed(np.full(7, np.nan), 0.02)  # a broken reading counts as a push
    with pytest.raises(ConfigError, match="push_torque"):
        PushWatch(np.array([8.0, 8, 8, 8, 3, 3, 0]))
