import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from haptwin.control.config import SafetyConfig
from haptwin.control.safety import Fault, SafetyStage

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
    assert outs[0][0] == pytest.approx(9.0)  # 1 N·m per tick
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
