import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from haptwin.control.arm.safety import Fault, SafetyStage
from haptwin.control.config import SafetyConfig

DT = 0.001
TAU_MAX = np.array([87.0] * 4 + [12.0] * 3)
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
vec7 = arrays(np.float64, 7, elements=any_float)
ages = st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True), st.floats(0, 0.019))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(vec7, vec7, ages, st.booleans()), min_size=1, max_size=40))
def test_output_is_always_finite_within_limits_and_rate(ticks):
    stage = SafetyStage(SafetyConfig(), DT)
    last = np.zeros(7)
    for tau, dq, age, press_reset in ticks:
        if press_reset:
            stage.reset()
        out = stage.apply(tau, dq, age)
        assert np.all(np.isfinite(out))
        assert np.all(np.abs(out) <= TAU_MAX + 1e-12)
        assert np.all(np.abs(out - last) <= 1.0 + 1e-9)
        last = out


@settings(deadline=None)  # no wall-clock bound on a shared machine
@given(
    st.floats(0.0, 1.0), st.floats(0.0, 1.0), arrays(np.float64, 7, elements=st.floats(-500, 500))
)
def test_weighted_mixes_of_any_finite_torques_pass_within_limits(w_real, w_virtual, tau):
    stage = SafetyStage(SafetyConfig(), DT)
    stage.apply(np.zeros(7), np.zeros(7), 0.0)
    for _ in range(100):
        out = stage.apply(w_real * tau + w_virtual * tau[::-1], np.zeros(7), 0.0)
        assert np.all(np.abs(out) <= TAU_MAX)


def fresh():
    stage = SafetyStage(SafetyConfig(), DT)
    stage.apply(np.zeros(7), np.zeros(7), 0.0)
    return stage


def test_a_finite_command_passes_after_its_ramp():
    stage = fresh()
    tau = np.array([3.0, -2.0, 0.5, 0.0, 1.0, -1.0, 0.2])
    for _ in range(3):
        out = stage.apply(tau, np.zeros(7), 0.001)
    assert out[0] == pytest.approx(3 * 0.999999)  # 1000 − 1e-3 N·m/s: 3 N·m takes 4 ticks
    out = stage.apply(tau, np.zeros(7), 0.001)
    np.testing.assert_allclose(out, tau)
    assert not stage.faults and not stage.stopped


def test_non_finite_command_latches_a_damped_stop_until_reset():
    stage = fresh()
    dq = np.array([1.0, -1.0, 0.5, 0, 0, 0, 0.2])
    out = stage.apply(np.array([np.nan] * 7), dq, 0.0)
    assert stage.faults == (Fault.NON_FINITE,)
    for _ in range(20):
        out = stage.apply(np.full(7, 5.0), dq, 0.0)  # later good commands are ignored
    np.testing.assert_allclose(out, -np.array(SafetyConfig().stop_damping) * dq)
    stage.reset()
    for _ in range(30):
        out = stage.apply(np.full(7, 5.0), dq, 0.0)
    np.testing.assert_allclose(out, np.full(7, 5.0))


def test_estop_ramps_the_torque_down_rather_than_cutting_it():
    stage = fresh()
    for _ in range(10):
        stage.apply(np.full(7, 10.0), np.zeros(7), 0.0)
    stage.estop()
    outs = [stage.apply(np.full(7, 10.0), np.zeros(7), 0.0).copy() for _ in range(12)]
    assert outs[0][0] == pytest.approx(9 * 0.999999)  # 10 ticks up, 1 down, 0.999999 N·m each
    assert outs[-1][0] == 0.0
    assert stage.faults == (Fault.ESTOP,)


def test_stale_packet_latches_and_no_packet_yet_only_holds():
    stage = SafetyStage(SafetyConfig(watchdog_s=0.02), DT)
    stage.apply(np.full(7, 5.0), np.zeros(7), None)
    assert stage.stopped and not stage.faults  # waiting, not faulted
    stage.apply(np.full(7, 5.0), np.zeros(7), 0.019)
    assert not stage.stopped
    stage.apply(np.full(7, 5.0), np.zeros(7), 0.021)
    assert stage.faults == (Fault.STALE_PACKET,)
    stage.apply(np.full(7, 5.0), np.zeros(7), 0.0)  # a fresh packet does not clear it
    assert stage.faults == (Fault.STALE_PACKET,)


def test_the_rate_limit_runs_from_what_the_robot_received_so_a_lost_packet_is_no_step():
    stage = fresh()
    sent = np.zeros(7)
    for _ in range(6):  # up to 5 N·m, the robot receiving every command
        sent = stage.apply(np.full(7, 5.0), np.zeros(7), 0.0, tau_J_d=sent).copy()
    assert sent[0] == pytest.approx(5.0)
    stage.estop()
    a = stage.apply(np.zeros(7), np.zeros(7), 0.0, tau_J_d=sent).copy()
    assert a[0] == pytest.approx(5.0 - 0.999999)
    # command a is lost: the robot still reports 5 N·m, and the next command starts there
    b = stage.apply(np.zeros(7), np.zeros(7), 0.0, tau_J_d=sent).copy()
    assert b[0] == pytest.approx(5.0 - 0.999999)
    assert np.all(np.abs(b - sent) <= 0.999999 + 1e-12)
    # limited from our own output instead, b would be 2 N·m (less the margin) from 5
    own = fresh()
    for _ in range(6):
        own.apply(np.full(7, 5.0), np.zeros(7), 0.0)
    own.estop()
    own.apply(np.zeros(7), np.zeros(7), 0.0)
    assert 5.0 - own.apply(np.zeros(7), np.zeros(7), 0.0)[0] == pytest.approx(2 * 0.999999)


def test_a_broken_tau_J_d_falls_back_to_the_previous_output_and_one_past_the_limits_is_clamped():
    stage = fresh()
    out = stage.apply(np.full(7, 0.5), np.zeros(7), 0.0, tau_J_d=np.full(7, np.nan))
    assert out == pytest.approx(np.full(7, 0.5))
    out = stage.apply(np.full(7, 0.5), np.zeros(7), 0.0, tau_J_d=np.zeros(3))
    assert out == pytest.approx(np.full(7, 0.5))
    # a reference past 87/12 N·m is clamped first: the output stays within the limits
    out = stage.apply(np.full(7, 200.0), np.zeros(7), 0.0, tau_J_d=np.full(7, 100.0))
    np.testing.assert_allclose(out, TAU_MAX)


def test_a_joint_moving_into_the_fr3_s_limit_stops_but_one_leaving_it_does_not():
    from haptwin.control.limits import JointLimits

    stage = SafetyStage(SafetyConfig(), 0.001)
    stage.set_joint_limits(JointLimits.of("fr3"))
    q = np.array([0.0, 0.0, 0.0, -2.0, 0.0, 0.58, 0.0])  # q6 0.035 rad from 0.5445
    dq = np.zeros(7)
    assert stage.check_joints(q, dq) == ""  # at rest near the limit: the move may leave
    dq[5] = 0.2  # moving away
    assert stage.check_joints(q, dq) == "" and not stage.faults
    dq[5] = -0.2  # moving into it
    reason = stage.check_joints(q, dq)
    assert reason == (
        "joint 6 at 0.5800 rad is within 0.050 rad of the FR3's limit 0.5445 rad "
        "and moving toward it"
    )
    assert stage.faults == (Fault.ARM_FAULT,)
    # the same pose on a Panda is far from its limit (-0.0175)
    panda = SafetyStage(SafetyConfig(), 0.001)
    panda.set_joint_limits(JointLimits.of("panda"))
    assert panda.check_joints(q, dq) == "" and not panda.faults
