"""ArmLoop without a robot: a fake driver, records made by hand."""

import numpy as np
import pytest

from haptwin.control.arm_loop import ArmLoop
from haptwin.control.arm_state import ArmState
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, Phase
from haptwin.control.ipc.layout import FAULT_BITS, bits
from haptwin.control.lab_config import StartupConfig
from haptwin.control.model import ArmModel
from haptwin.control.safety import Fault

NEUTRAL = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])


class FakeDriver:
    def __init__(self, model):
        self.name = "fake"
        self.model = model
        self.recovered = 0

    def read(self):
        raise NotImplementedError

    def write(self, tau):
        pass

    def recover(self):
        self.recovered += 1


@pytest.fixture(scope="module")
def model():
    return ArmModel()


def state(q, t, **kw):
    return ArmState(
        t, np.asarray(q, float), np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(3), np.eye(3), **kw
    )


def record(q, t, phase, faults=0, resets=0):
    r = np.zeros(RECORD_WIDTH)
    r[RECORD["time"]], r[RECORD["phase"]] = t, phase
    r[RECORD["tick"]] = round(t * 1000)  # the peer ticks with us
    r[RECORD["q"]] = q
    r[RECORD["faults"]], r[RECORD["resets_seen"]] = faults, resets
    return r


def run_to(loop, q, phase, peer_phase, t=0.0, limit=20000):
    for _ in range(limit):
        t += 0.001
        loop.step(state(q, t), record(q, t, peer_phase), t)
        if loop.phase is phase:
            return t
    raise AssertionError(f"stuck in {loop.phase}")


def test_the_start_up_phases_lead_to_coupling(model):
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    t = run_to(slave, NEUTRAL, Phase.AT_NEUTRAL, Phase.TO_NEUTRAL)
    assert slave.reached_neutral
    t = run_to(slave, NEUTRAL, Phase.ALIGN, Phase.AT_NEUTRAL, t)
    run_to(slave, NEUTRAL, Phase.COUPLED, Phase.ALIGN, t)
    master = ArmLoop("master", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    t = run_to(master, NEUTRAL, Phase.ALIGN, Phase.AT_NEUTRAL)
    t = run_to(master, NEUTRAL, Phase.ALIGN, Phase.ALIGN, t, limit=100)  # holds meanwhile
    run_to(master, NEUTRAL, Phase.COUPLED, Phase.COUPLED, t, limit=2)


def test_the_slave_aligns_slowly_to_a_master_that_stands_elsewhere(model):
    cfg = StartupConfig(align_speed=0.1)
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), cfg, NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.ALIGN, True
    master_q = NEUTRAL + 0.05
    for k in range(1, 200):
        tau = slave.step(
            state(NEUTRAL, k * 1e-3), record(master_q, k * 1e-3, Phase.ALIGN), k * 1e-3
        )
        assert np.all(np.abs(tau) <= np.array(CouplingConfig().safety.limits.tau_max))
    # after 0.2 s the reference has moved at most 0.02 rad: no jump toward the master
    assert np.max(np.abs(slave._align.q - NEUTRAL)) <= 0.1 * 0.2 + 1e-9
    assert slave.phase is Phase.ALIGN


def test_a_fault_on_the_other_arm_stops_this_one_with_a_ramp(model):
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    t = run_to(slave, NEUTRAL, Phase.COUPLED, Phase.ALIGN)
    q = NEUTRAL + 0.02  # the slave lags: it pushes toward the master
    tau = slave.step(state(q, t), record(NEUTRAL, t, Phase.COUPLED), t)
    peer_fault = bits(["estop"], FAULT_BITS)
    for _ in range(49):
        t += 0.001
        last = tau.copy()
        tau = slave.step(state(q, t), record(NEUTRAL, t, Phase.COUPLED, faults=peer_fault), t)
        assert np.max(np.abs(tau - last)) <= 1.0 + 1e-12  # ramps, never steps
    assert Fault.PEER_FAULT in slave.safety.faults


def test_a_stale_peer_and_a_robot_error_latch_and_only_reset_clears(model):
    driver = FakeDriver(model)
    master = ArmLoop("master", driver, CouplingConfig(), StartupConfig(), NEUTRAL)
    t = run_to(master, NEUTRAL, Phase.COUPLED, Phase.COUPLED)
    old = record(NEUTRAL, t, Phase.COUPLED)
    for k in range(19):  # the slave's record stops moving: it ages by our ticks
        master.step(state(NEUTRAL, t + k * 1e-3), old, t + k * 1e-3)
    assert not master.safety.faults  # 19 ms: within the 20 ms watchdog
    for k in range(19, 22):
        master.step(state(NEUTRAL, t + k * 1e-3), old, t + k * 1e-3)
    assert Fault.STALE_PACKET in master.safety.faults
    t += 0.05
    err = state(NEUTRAL, t + 0.06, errors=("joint_reflex",))
    master.step(err, record(NEUTRAL, t + 0.06, Phase.COUPLED), t + 0.06)
    assert Fault.ARM_FAULT in master.safety.faults and "joint_reflex" in master.reason
    for k in range(100):  # nothing clears by itself
        now = t + 0.07 + k * 1e-3
        master.step(state(NEUTRAL, now), record(NEUTRAL, now, Phase.COUPLED), now)
    assert master.safety.faults
    master.reset(err, t + 0.2, resets=1)
    assert driver.recovered == 1 and not master.safety.faults
    assert master.phase is Phase.ALIGN  # coupling only after a new alignment


def test_the_peer_fault_of_an_arm_that_has_not_yet_reset_is_ignored(model):
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    slave.reset(state(NEUTRAL, 0.0), 0.0, resets=1)
    fault = bits(["estop"], FAULT_BITS)
    slave.step(state(NEUTRAL, 0.001), record(NEUTRAL, 0.001, Phase.ALIGN, fault, resets=0), 0.001)
    assert not slave.safety.faults
    slave.step(state(NEUTRAL, 0.002), record(NEUTRAL, 0.002, Phase.ALIGN, fault, resets=1), 0.002)
    assert Fault.PEER_FAULT in slave.safety.faults


def test_a_stall_of_the_shared_clock_ages_nothing(model):
    """Both arms' ticks stop together (one simulator serving both, a paused machine): the
    wall-clock gap is no sign of a dead peer, and the watchdog stays quiet."""
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    t = run_to(slave, NEUTRAL, Phase.COUPLED, Phase.ALIGN)
    before = record(NEUTRAL, t, Phase.COUPLED)
    t += 0.2  # 200 ms without a tick on either side; this arm resumes first
    slave.step(state(NEUTRAL, t), before, t)  # the master's record is 200 ms old by the wall
    for _ in range(10):
        t += 0.001
        slave.step(state(NEUTRAL, t), record(NEUTRAL, t, Phase.COUPLED), t)
    assert not slave.safety.faults
