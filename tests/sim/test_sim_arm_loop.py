"""The simulated pair under the one arm loop (``control.arm.arm_loop``, ``control.link.lockstep``):
start-up phases, the lab's align walk (``control.arm.align``), confirmations and the cap."""

import numpy as np
import pytest

from haptwin.control.arm.ik import solve_ik
from haptwin.control.arm.latched import StopLatched
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.lab_link import Phase
from haptwin.control.ipc.layout import TrialState, field
from haptwin.control.lab_config import StartupConfig
from haptwin.sim.session import SimSession

STARTUP = StartupConfig()


@pytest.fixture
def session():
    return SimSession(calibrate=False)


def lifted(world):
    """The slave's peg 16 cm above the table, clear of everything, and the master turned
    0.15 rad further at its base (as after an e-stop while a hand moved it)."""
    q_slave = world.neutral_q.copy()
    q_slave[1] -= 0.25
    q_master = q_slave.copy()
    q_master[0] += 0.15
    return q_slave, q_master


def phases(row):
    return Phase(int(field(row, "phase_m"))), Phase(int(field(row, "phase_s")))


def ticks_to_couple(session, limit=6_000, seen=None):
    """Ticks before the slave is coupled; the row of its first coupled tick. ``seen``
    collects the slave's phases on the way."""
    for k in range(limit):
        row = session.tick()
        if seen is not None:
            seen.append(phases(row)[1])
        if phases(row)[1] is Phase.COUPLED:
            return k, row
        assert not np.any(field(row, "f_h"))  # the hands are off until coupling
    raise AssertionError("the align phase did not end")


def test_the_first_ticks_run_the_lab_s_start_up_and_then_the_arms_are_coupled(session):
    # Both arms are placed at the neutral pose: nothing to move there, the wait for the
    # other arm, the align walk's path checked (a sample per tick) with nowhere to go.
    seen = []
    ticks, row = ticks_to_couple(session, seen=seen)
    assert 3 <= ticks <= 8
    order = list(dict.fromkeys(seen))
    assert order == [Phase.TO_NEUTRAL, Phase.AT_NEUTRAL, Phase.ALIGN, Phase.COUPLED]
    for _ in range(2):  # the master follows the slave into coupling
        row = session.tick()
    assert phases(row) == (Phase.COUPLED, Phase.COUPLED)
    assert session.latched == []


def test_after_a_reset_the_slave_walks_slowly_to_a_master_that_stands_elsewhere(session):
    world = session.world
    q_slave, q_master = lifted(world)
    world.reset(q_master, q_slave)
    session.apply(cmd.Reset())
    slave_q = []
    real_tick = session.tick

    def tick():
        row = real_tick()
        slave_q.append(field(row, "q_s").copy())
        return row

    session.tick = tick
    ticks, row = ticks_to_couple(session)
    slave_q.pop()  # the coupled tick's
    assert phases(session.tick()) == (Phase.COUPLED, Phase.COUPLED)  # the master follows
    # the reference walked 0.15 rad at the align speed (0.1 rad/s): about 1.5 s of ALIGN
    expected = 0.15 / STARTUP.align_speed / world.timestep
    assert 0.95 * expected <= ticks <= 1.3 * expected
    slave_q = np.array(slave_q)
    speed = np.abs(np.diff(slave_q[:, 0])) / world.timestep
    assert speed.max() < 2 * STARTUP.align_speed  # slowly, as the lab's slave does
    m, s = field(row, "q_m"), field(row, "q_s")
    assert abs(m[0] - q_master[0]) < STARTUP.align_tolerance  # the master held still
    assert np.max(np.abs(s - m)) < STARTUP.align_tolerance
    assert session.latched == []


def test_a_master_pushed_away_during_align_latches_startup_until_a_reset(session):
    world = session.world
    q_slave, q_master = lifted(world)
    world.reset(q_master, q_slave)
    session.apply(cmd.Reset())
    for _ in range(200):  # a hand shoves the master sideways while the slave aligns
        session.tick()
        world.master.apply_wrench("ee", np.array([0.0, 60.0, 0.0, 0.0, 0.0, 0.0]))
    for _ in range(400):
        session.tick()
    # the slave's walk refused the moving master; the master stops because it sees that
    assert "startup" in session.latched and "peer_fault" in session.latched
    assert "the master moved" in session.pair.slave_loop.reason
    assert phases(session.row) == (Phase.ALIGN, Phase.ALIGN)  # never coupled
    world.master.clear_wrenches()
    session.apply(cmd.Reset())
    assert session.latched == []
    ticks_to_couple(session)
    assert phases(session.tick()) == (Phase.COUPLED, Phase.COUPLED)


def test_a_trial_start_places_the_arms_and_couples_after_the_align_tick(session):
    for _ in range(50):
        session.tick()
    reply = session.apply(cmd.StartTrial(participant_seed=0, autopilot=True))
    assert reply["trial_id"] == 1
    assert phases(session.tick())[1] is Phase.TO_NEUTRAL  # placed there: nothing to move
    ticks, _ = ticks_to_couple(session)
    assert ticks <= 8
    for _ in range(300):
        session.tick()
    assert np.linalg.norm(field(session.row, "f_h")) > 0  # the simulated operator holds it


def test_a_walk_through_the_start_holes_wall_is_refused_and_the_slave_holds(session):
    # The slave's peg in the start hole, the master turned at its base: the walk would
    # drag the peg through the hole's wall. The lab's path check refuses it.
    world = session.world
    q_master = world.neutral_q.copy()
    q_master[0] += 0.15
    world.reset(q_master, world.neutral_q)
    states = world.master.read(), world.slave.read()
    for loop, state in zip(session.pair.loops, states, strict=True):
        loop.start_aligned(state)  # no reset's check first: the loop's own refuses
    for _ in range(300):
        session.tick()
    assert session.latched == ["peer_fault", "startup"]  # the master stops for the slave
    reason = session.pair.slave_loop.reason
    assert "align walk to the master's pose refused" in reason
    assert "from the start hole block" in reason
    np.testing.assert_allclose(field(session.row, "q_s"), world.neutral_q, atol=0.01)
    # the simulation's way out: the reset places both arms at the neutral pose
    session.apply(cmd.Reset())
    assert session.latched == []
    _, row = ticks_to_couple(session)
    np.testing.assert_allclose(field(row, "q_m"), world.neutral_q, atol=0.01)
    np.testing.assert_allclose(field(row, "q_s"), world.neutral_q, atol=0.01)


def test_a_reset_with_the_peg_in_the_finish_hole_places_the_arms_at_the_start(session):
    world = session.world
    finish = world.layout.finish_hole
    tip, rotation = world.slave.model.ee_pose(world.neutral_q)
    bottom = np.array([*finish.xy, world.layout.table_height + finish.height - finish.depth])
    q_in = solve_ik(world.slave.model, bottom + [0, 0, 0.01], rotation, world.neutral_q)
    q_master = q_in.copy()
    q_master[0] += 0.05  # the master a little beside it, as after a trial
    world.reset(q_master, q_in)
    assert "refused" in session.walk_check(q_master, q_in).run()
    session.apply(cmd.Reset())
    assert session.latched == []
    _, row = ticks_to_couple(session)
    np.testing.assert_allclose(field(row, "q_s"), world.neutral_q, atol=0.01)


def test_a_trial_start_changes_nothing_before_its_last_step():
    session = SimSession(autopilot=True)
    for _ in range(50):
        session.tick()
    pair, state = session.pair, session.trial_state
    steps = session.rebuild_steps(cmd.StartTrial(participant_seed=1, autopilot=True))
    taken = 0
    with pytest.raises(StopIteration) as done:
        while True:
            next(steps)
            taken += 1
            assert session.pair is pair and session.trial_state == state  # not yet
            session.tick()  # the arms go on under the running loops meanwhile
    # checks, the hands, the loops; the swap is the last step
    assert taken == 3
    assert session.pair is not pair and session.pair.slave_loop.phase is Phase.TO_NEUTRAL
    assert done.value.value["trial_id"] == session.trial_id
    assert session.trial_state == TrialState.ARMED
    assert session.participant_seed == 1


def test_a_refused_or_cancelled_rebuild_changes_nothing():
    session = SimSession(autopilot=True)
    session.apply(cmd.EStop())
    pair = session.pair
    with pytest.raises(StopLatched):  # refused at its first step
        next(session.rebuild_steps(cmd.StartTrial(participant_seed=0, autopilot=True)))
    steps = session.rebuild_steps(cmd.Reset())
    next(steps)
    next(steps)
    steps.close()  # what an E-STOP during it does
    assert session.pair is pair and "estop" in session.latched


def test_cap_every_phase_in_simulation_the_master_s_align_hold_passes_its_cap(session):
    from haptwin.control.laws.master_cap import MasterCap, handle_force

    world = session.world
    q_slave, q_master = lifted(world)
    world.reset(q_master, q_slave)
    session.apply(cmd.Reset())
    cap = MasterCap()
    session.tick()
    world.master.apply_wrench("ee", np.array([0.0, 60.0, 0.0, 0.0, 0.0, 0.0]))  # a hand's push
    scales = []
    for _ in range(250):
        row = session.tick()
        assert phases(row) == (Phase.ALIGN, Phase.ALIGN)
        if session.latched:  # the hold gave way: the walk to a moving master refuses
            assert "the master moved" in session.pair.slave_loop.reason
            break
        tau, q = field(row, "tau_cmd_m"), field(row, "q_m")
        assert np.all(np.abs(tau) <= np.asarray(cap.tau_max) + 1e-9)
        force = np.linalg.norm(handle_force(tau, world.master.model.jacobian(q)))
        assert force <= cap.force_max + 1e-6
        scales.append(field(row, "master_cap"))
    world.master.clear_wrenches()
    assert min(scales) < 0.9  # the hold met the hand with no more than the cap


def test_without_autoconfirm_the_simulated_slave_waits_for_the_console_s_word():
    from haptwin.control.ipc.lab_link import Motion
    from haptwin.control.ipc.refusal import StateRefused
    from haptwin.runtime.supervisor import row_phases

    session = SimSession(calibrate=False, autoconfirm=False)
    for _ in range(300):
        row = session.tick()
    # the slave's walk is checked and waits for the word, the master holds
    assert phases(row) == (Phase.ALIGN, Phase.ALIGN)
    assert field(row, "awaiting_s") == Motion.ALIGN and field(row, "awaiting_m") == 0
    assert row_phases(row)["slave"] == {"phase": "align", "awaiting": "align"}
    assert session.awaiting == "slave: align"
    with pytest.raises(StateRefused, match="no arm waits for descend .*slave: align"):
        session.apply(cmd.ConfirmMotion("descend"))
    assert phases(session.tick()) == (Phase.ALIGN, Phase.ALIGN)  # a wrong word moves nothing
    session.apply(cmd.ConfirmMotion("align"))
    ticks_to_couple(session)
    assert phases(session.tick()) == (Phase.COUPLED, Phase.COUPLED)
    assert session.awaiting == "" and session.latched == []
