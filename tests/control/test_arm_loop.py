"""ArmLoop without a robot: a fake driver, records made by hand."""

import numpy as np
import pytest

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.safety import Fault
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, Motion, Phase
from haptwin.control.ipc.layout import FAULT_BITS, bits
from haptwin.control.lab_config import StartupConfig
from haptwin.control.model import ArmModel
from haptwin.errors import ConfigError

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


def state(q, t, tau_J_d=None, **kw):
    tau_J_d = np.zeros(7) if tau_J_d is None else tau_J_d
    return ArmState(
        t, np.asarray(q, float), np.zeros(7), np.zeros(7), tau_J_d, np.zeros(3), np.eye(3), **kw
    )


def record(q, t, phase, faults=0, resets=0):
    r = np.zeros(RECORD_WIDTH)
    r[RECORD["time"]], r[RECORD["phase"]] = t, phase
    r[RECORD["tick"]] = round(t * 1000)  # the peer ticks with us
    r[RECORD["q"]] = q
    r[RECORD["faults"]], r[RECORD["resets_seen"]] = faults, resets
    return r


def run_to(loop, q, phase, peer_phase, t=0.0, limit=20000, confirm=True):
    """Step until ``loop`` is in ``phase``, giving the console's word to each motion it
    waits for (unless ``confirm`` is False)."""
    for _ in range(limit):
        t += 0.001
        if confirm and loop.awaiting is not Motion.NONE:
            assert loop.confirm(loop.awaiting)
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
    for k in range(1, 100):  # no walk before the console's word: the slave holds
        slave.step(state(NEUTRAL, k * 1e-3), record(master_q, k * 1e-3, Phase.ALIGN), k * 1e-3)
    assert slave.awaiting is Motion.ALIGN and slave._align is None
    assert not slave.confirm(Motion.DESCEND)  # a word for another motion changes nothing
    assert slave.confirm(Motion.ALIGN)
    for k in range(100, 299):
        tau = slave.step(
            state(NEUTRAL, k * 1e-3), record(master_q, k * 1e-3, Phase.ALIGN), k * 1e-3
        )
        assert np.all(np.abs(tau) <= np.array(CouplingConfig().safety.limits.tau_max))
    # after 0.2 s the reference has moved at most 0.02 rad: no jump toward the master
    assert np.max(np.abs(slave._align.reference.q - NEUTRAL)) <= 0.1 * 0.2 + 1e-9
    assert slave.awaiting is Motion.NONE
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
    assert Fault.ARM_FAULT in master.safety.faults and "joint_reflex" in master.watch.reason
    assert master.reason.startswith("no news from the slave arm for 2")  # the first latch's
    for k in range(100):  # nothing clears by itself
        now = t + 0.07 + k * 1e-3
        master.step(state(NEUTRAL, now), record(NEUTRAL, now, Phase.COUPLED), now)
    assert master.safety.faults
    master.reset(err, t + 0.2, resets=1)
    assert not master.safety.faults and master.recovering and driver.recovered == 0
    peer = record(NEUTRAL, t + 0.2, Phase.ALIGN, resets=1)
    master.step(err, peer, t + 0.2)  # this tick's record tells the slave: recovering
    assert driver.recovered == 0 and master.recovering
    master.step(err, peer, t + 0.201)  # libfranka's recovery, off the reset's tick
    assert driver.recovered == 1 and not master.recovering and not master.safety.faults
    master.step(state(NEUTRAL, t + 0.202), record(NEUTRAL, t + 0.202, Phase.ALIGN, resets=1), 0)
    assert not master.safety.faults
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


class RobotClockDriver(FakeDriver):
    """A driver that reports the robot time between states, as the real ones do."""

    def __init__(self, model, elapsed=0.001):
        super().__init__(model)
        self.elapsed = elapsed


def test_the_watchdog_counts_the_robots_milliseconds_not_this_loops_passes(model):
    driver = RobotClockDriver(model)
    master = ArmLoop("master", driver, CouplingConfig(), StartupConfig(), NEUTRAL)
    t = run_to(master, NEUTRAL, Phase.COUPLED, Phase.COUPLED)
    old = record(NEUTRAL, t, Phase.COUPLED)
    master.step(state(NEUTRAL, t), old, t)  # the slave's record stands still: 1 ms old
    driver.elapsed = 0.0044  # the loop is late: each read skips states of the robot
    for _ in range(4):  # 1 + 4 × 4.4 = 18.6 ms of robot time: within the 20 ms watchdog
        master.step(state(NEUTRAL, t), old, t)
    assert not master.safety.faults
    master.step(state(NEUTRAL, t), old, t)  # 23 ms, after 6 passes (not 21)
    assert master.safety.faults == (Fault.STALE_PACKET,)
    assert master.reason == "no news from the slave arm for 23 ms of this robot's clock"


def test_an_arm_at_neutral_waits_for_one_still_connecting_without_a_stop(model):
    # The other arm samples its sensor at rest before it takes control and publishes
    # nothing meanwhile; holding the neutral pose needs nothing of it (the start-up
    # timeout still bounds the wait).
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.AT_NEUTRAL, True
    connecting = record(NEUTRAL, 0.0, Phase.CONNECTING)
    for k in range(30):
        slave.step(state(NEUTRAL, k * 1e-3), connecting, k * 1e-3)
    assert slave.safety.faults == ()
    assert slave.phase is Phase.AT_NEUTRAL


def test_a_stale_record_of_an_arm_still_connecting_says_so(model):
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.ALIGN, True  # it follows the master now
    connecting = record(NEUTRAL, 0.0, Phase.CONNECTING)
    for k in range(30):
        slave.step(state(NEUTRAL, k * 1e-3), connecting, k * 1e-3)
    assert slave.safety.faults == (Fault.STALE_PACKET,)
    assert "the master arm is still connecting" in slave.reason


def test_the_start_up_timeout_runs_on_the_robot_clock(model):
    cfg = StartupConfig(phase_timeout_s=0.05)
    driver = RobotClockDriver(model, elapsed=0.010)  # 10 robot ms per state
    slave = ArmLoop("slave", driver, CouplingConfig(), cfg, NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.AT_NEUTRAL, True
    for k in range(7):  # 7 states, 60 robot ms after the first: past the 50 ms timeout
        slave.step(state(NEUTRAL, k * 1e-3), None, k * 1e-3)
    assert slave.safety.faults == (Fault.STARTUP,)
    assert "did not get ready in time" in slave.reason


class EchoDriver(RobotClockDriver):
    """A robot whose tau_J_d is the command it received, unless a command is lost."""

    echoes_commands = True


def test_lost_commands_seen_in_tau_J_d_latch_before_the_robot_gives_up(model):
    driver = EchoDriver(model)
    slave = ArmLoop("slave", driver, CouplingConfig(), StartupConfig(), NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.ALIGN, True
    q = NEUTRAL + 0.01  # the reference walks: the commands change every tick
    received = np.zeros(7)
    t = 0.001
    slave.step(state(q, t, tau_J_d=received), record(NEUTRAL, t, Phase.AT_NEUTRAL), t)
    assert slave.confirm(Motion.ALIGN)
    for _ in range(20):  # every command arrives: tau_J_d is the last one sent
        t += 0.001
        sent = slave.step(state(q, t, tau_J_d=received), record(NEUTRAL, t, Phase.AT_NEUTRAL), t)
        received = sent
    assert not slave.safety.faults
    for k in range(16):  # the link drops every command from now on: tau_J_d stays behind
        t += 0.001  # (this tick's state still confirms the last command that arrived)
        slave.step(state(q, t, tau_J_d=received), record(NEUTRAL, t, Phase.AT_NEUTRAL), t)
        assert bool(slave.safety.faults) == (k == 15), k  # at 15 robot ms, before the 20
    assert "received no new command of haptwin's for 15 ms" in slave.reason


def test_one_reset_recovers_both_arms_while_one_of_them_runs_its_error_recovery(model):
    from haptwin.control.arm.arm_record import fill_record

    master_driver, slave_driver = RobotClockDriver(model), RobotClockDriver(model)
    master = ArmLoop("master", master_driver, CouplingConfig(), StartupConfig(), NEUTRAL)
    slave = ArmLoop("slave", slave_driver, CouplingConfig(), StartupConfig(), NEUTRAL)
    for loop in (master, slave):
        loop.phase, loop.reached_neutral = Phase.COUPLED, True
    records = {"master": np.zeros(RECORD_WIDTH), "slave": np.zeros(RECORD_WIDTH)}
    t, tick = 0.0, 0

    def tick_arm(loop, s, now):
        peer = records["slave" if loop.role == "master" else "master"]
        tau = loop.step(s, peer, now)
        fill_record(records[loop.role], loop, s, tau, tick, 1000.0)

    reflex = state(NEUTRAL, 0.0, errors=("joint_reflex",))
    for _ in range(5):  # a reflex on the master: both arms stop
        t, tick = t + 0.001, tick + 1
        tick_arm(master, reflex, t)
        tick_arm(slave, state(NEUTRAL, t), t)
    assert Fault.ARM_FAULT in master.safety.faults and Fault.PEER_FAULT in slave.safety.faults
    # one press of reset: both arms act on it at their next tick
    t, tick = t + 0.001, tick + 1
    master.reset(reflex, t, resets=1)
    slave.reset(state(NEUTRAL, t), t, resets=1)
    tick_arm(master, reflex, t)  # publishes "recovering"
    tick_arm(slave, state(NEUTRAL, t), t)
    # the master's process blocks in libfranka's recovery for 2 s of robot time; the
    # slave keeps ticking against its frozen record
    for _ in range(2000):
        t += 0.001
        tick_arm(slave, state(NEUTRAL, t), t)
    assert not slave.safety.faults, slave.reason
    tick, t = tick + 1, t + 0.001
    tick_arm(master, reflex, t)  # the recovery itself
    assert master_driver.recovered == 1 and not master.recovering
    for _ in range(50):
        t, tick = t + 0.001, tick + 1
        tick_arm(master, state(NEUTRAL, t), t)
        tick_arm(slave, state(NEUTRAL, t), t)
    assert not master.safety.faults and not slave.safety.faults
    assert master.reason == slave.reason == ""


def test_a_recovery_that_never_ends_trips_the_watchdog_with_its_reason(model):
    slave = ArmLoop("slave", RobotClockDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.ALIGN, True
    frozen = record(NEUTRAL, 0.0, Phase.ALIGN)
    frozen[RECORD["recovering"]] = 1.0
    for k in range(10_100):  # 10.1 s of robot time
        slave.step(state(NEUTRAL, k * 1e-3), frozen, k * 1e-3)
    assert Fault.STALE_PACKET in slave.safety.faults
    assert "error recovery took longer than 10 s" in slave.reason


def test_an_fr3_arm_uses_the_fr3_s_joint_limits(model):
    from haptwin.errors import ConfigError

    driver = FakeDriver(model)
    driver.robot_type = "fr3"
    low_wrist = NEUTRAL.copy()
    low_wrist[5] = 0.3  # fine for a Panda (q6 ≥ -0.0175), past an FR3's 0.5445
    with pytest.raises(ConfigError, match="slave's neutral pose.*joint 6 .*FR3's limit 0.5445"):
        ArmLoop("slave", driver, CouplingConfig(), StartupConfig(), low_wrist)
    ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), low_wrist)  # a Panda
    loop = ArmLoop("slave", driver, CouplingConfig(), StartupConfig(), NEUTRAL)
    near = NEUTRAL.copy()
    near[5] = 0.56
    moving = state(near, 0.001)
    moving.dq[5] = -0.3
    loop.step(moving, None, 0.001)
    assert Fault.ARM_FAULT in loop.safety.faults
    assert loop.reason.startswith("joint 6 at 0.5600 rad is within 0.050 rad of the FR3's")


def test_the_master_s_filter_takes_the_noise_the_slave_calibrated_at_rest(model):
    from haptwin.control.config import KalmanNoise

    slave_noise = KalmanNoise(process=(50.0,) * 7, measurement=(0.0004,) * 7)
    master = ArmLoop("master", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    assert master.side.filter.noise == CouplingConfig().torque.kalman
    t = run_to(master, NEUTRAL, Phase.ALIGN, Phase.AT_NEUTRAL)
    peer = record(NEUTRAL, t + 0.001, Phase.COUPLED)
    peer[RECORD["noise_r"]], peer[RECORD["noise_q"]] = 0.0004, 50.0
    master.step(state(NEUTRAL, t + 0.001), peer, t + 0.001)
    assert master.phase is Phase.COUPLED and master.filter_noise == "slave at rest"
    assert master.side.filter.noise == slave_noise


def test_a_confirmation_during_a_latched_stop_is_not_kept_for_after_the_reset(model):
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.ALIGN, True
    slave.step(state(NEUTRAL, 0.001), record(NEUTRAL + 0.05, 0.001, Phase.ALIGN), 0.001)
    assert slave.awaiting is Motion.ALIGN
    slave.estop()
    assert not slave.confirm(Motion.ALIGN)
    slave.reset(state(NEUTRAL, 0.002), 0.002, 1)
    for k in range(3, 200):
        slave.step(
            state(NEUTRAL, k * 1e-3), record(NEUTRAL + 0.05, k * 1e-3, Phase.ALIGN), k * 1e-3
        )
    assert slave.awaiting is Motion.ALIGN and slave._align is None  # waits for a new word


def test_the_watchdog_starts_from_zero_once_the_other_arm_has_started(model):
    # The other arm connects (and samples its sensor at rest) for 0.5 s while this one
    # waits at the neutral pose; its first record in the loop carries tick 0, as did its
    # record while connecting. The wait is not counted against it once it is at neutral.
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    slave.phase, slave.reached_neutral = Phase.AT_NEUTRAL, True
    connecting = record(NEUTRAL, 0.0, Phase.CONNECTING)
    connecting[RECORD["tick"]] = 0
    t = 0.0
    for _ in range(500):
        t += 0.001
        slave.step(state(NEUTRAL, t), connecting, t)
    ready = record(NEUTRAL, t, Phase.AT_NEUTRAL)
    ready[RECORD["tick"]] = 0  # the loop's first tick, already at the neutral pose
    for _ in range(3):  # the same record for three of this arm's ticks
        t += 0.001
        slave.step(state(NEUTRAL, t), ready, t)
    assert slave.safety.faults == (), slave.reason
    assert slave.phase is Phase.ALIGN


def test_the_lost_command_watch_takes_the_labs_setting(model):
    assert (
        ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL).watch.lost_s
        == 0.015
    )
    loose = StartupConfig(lost_command_s=0.1)
    assert ArmLoop("slave", FakeDriver(model), CouplingConfig(), loose, NEUTRAL).watch.lost_s == 0.1
    with pytest.raises(ConfigError, match="lost_command_s"):
        StartupConfig(lost_command_s=0.0)


def _coupled_master(model, **kw):
    master = ArmLoop(
        "master",
        FakeDriver(model),
        CouplingConfig(condition="torque"),
        StartupConfig(),
        NEUTRAL,
        **kw,
    )
    t = run_to(master, NEUTRAL, Phase.ALIGN, Phase.AT_NEUTRAL)
    return master, run_to(master, NEUTRAL, Phase.COUPLED, Phase.COUPLED, t, limit=2)


def test_torque_coupling_over_a_link_measured_slow_latches_link_delay_without_passivity(model):
    master, t = _coupled_master(model)
    slow = 0.03  # the slave measures 30 ms one way
    for k in range(49):  # a short run of slow records is not enough
        t += 0.001
        peer = record(NEUTRAL, t, Phase.COUPLED)
        peer[RECORD["link_delay"]] = slow if k else 0.001
        master.step(state(NEUTRAL, t), peer, t)
    assert Fault.LINK_DELAY not in master.safety.faults
    for _ in range(50):
        t += 0.001
        peer = record(NEUTRAL, t, Phase.COUPLED)
        peer[RECORD["link_delay"]] = slow
        master.step(state(NEUTRAL, t), peer, t)
    assert Fault.LINK_DELAY in master.safety.faults
    assert "30.0 ms" in master.reason and "passivity" in master.reason
    assert master.fault_bits == bits(["link_delay"], FAULT_BITS)


def test_passivity_runs_on_a_real_arm_s_side_and_its_energy_travels_in_the_record(model):
    master, t = _coupled_master(model, passivity="two-layer")
    assert master.side.port is not None
    peer = record(NEUTRAL, t + 0.001, Phase.COUPLED)
    peer[RECORD["link_delay"]] = 0.2  # slow, but passive: no link_delay fault
    peer[RECORD["energy_out"]] = np.full(7, 0.25)
    packet = master._packet(peer)
    assert np.array_equal(packet.energy, np.full(7, 0.25))
    for _ in range(100):
        t += 0.001
        peer[RECORD["time"]], peer[RECORD["tick"]] = t, round(t * 1000)
        master.step(state(NEUTRAL, t), peer, t)
    assert not master.safety.faults
    # without passivity the packet carries no energy
    plain, _ = _coupled_master(model)
    assert plain.side.port is None and plain._packet(peer).energy is None
