"""The simulated session without a process around it: commands and long holds."""

import numpy as np
import pytest

from haptwin.control.arm.latched import StopLatched
from haptwin.control.arm.safety import Fault
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import TrialState, field
from haptwin.errors import HaptwinError
from haptwin.sim.session import SimSession


@pytest.fixture(scope="module")
def session():
    return SimSession()


def test_the_interactive_hand_holds_the_arms_for_20_s_under_torque_coupling(session):
    # The squashed sensor bias pushes the redundant arms' self-motion; the operator's
    # second hand must keep it from drifting into a joint limit.
    session.apply(cmd.Reset())
    q0 = session.last_states[0].q
    for _ in range(20_000):
        row = session.tick()
        m, s = session.last_states
        assert m.ok and s.ok, (m.errors, s.errors)
    assert np.max(np.abs(field(row, "q_m") - q0)) < 0.2


def test_a_refused_command_changes_nothing(session):
    before = session.layout
    with pytest.raises(HaptwinError, match="overlaps"):
        session.apply(cmd.MoveObstacle("obstacle_1", *session.layout.start_hole.xy))
    with pytest.raises(HaptwinError, match="no obstacle"):
        session.apply(cmd.RemoveObstacle("nope"))
    assert session.layout == before
    assert session.layout_version == 0


def test_the_hand_target_moves_the_master(session):
    session.apply(cmd.Reset())
    x0 = session.last_states[0].ee_position
    # Straight up: the peg comes out of the start hole with the master.
    session.apply(cmd.SetHandTarget(x0[0], x0[1], x0[2] + 0.08))
    for _ in range(3000):
        session.tick()
    moved = session.last_states[0].ee_position - x0
    assert moved[2] > 0.06 and np.hypot(*moved[:2]) < 0.01
    block_top = session.layout.at((0, 0), session.layout.start_hole.height)[2]
    assert session.world.peg_tip()[2] > block_top


def test_row_fields_hold_what_their_names_say(session):
    from haptwin.control.ipc.layout import CONDITION_CODES, WIDTH

    session.apply(cmd.SetCondition("position"))
    row = session.tick().copy()
    m, s = session.last_states
    assert row.shape == (WIDTH,)
    assert field(row, "t") == m.time
    np.testing.assert_array_equal(field(row, "q_m"), m.q)
    np.testing.assert_array_equal(field(row, "dq_s"), s.dq)
    np.testing.assert_array_equal(field(row, "tau_J_s"), s.tau_J)
    np.testing.assert_allclose(
        field(row, "tau_ext_m"), m.tau_J - session.world.master.model.gravity(m.q)
    )
    np.testing.assert_array_equal(field(row, "x_s"), s.ee_position)
    np.testing.assert_array_equal(field(row, "R_s").reshape(3, 3), s.ee_rotation)
    np.testing.assert_array_equal(field(row, "R_m").reshape(3, 3), m.ee_rotation)
    np.testing.assert_array_equal(field(row, "puck"), session.last_view.puck)
    # The simulated robots' echo: the command each last received (the rate limit's ref).
    np.testing.assert_array_equal(field(row, "tau_J_d_m"), m.tau_J_d)
    np.testing.assert_array_equal(field(row, "tau_J_d_s"), s.tau_J_d)
    assert CONDITION_CODES[int(field(row, "condition"))] == "position"
    assert field(row, "tick") == session.tick_count - 1
    assert field(row, "fixture_distance") == session.pair.master.fixture.distance
    assert field(row, "layout_version") == session.layout_version
    assert field(row, "compute_us") == 0.0 and field(row, "missed_ticks") == 0.0
    session.apply(cmd.SetCondition("torque"))


def run_until(session, predicate, max_ticks=20_000):
    for _ in range(max_ticks):
        row = session.tick()
        if predicate(row):
            return row
    raise AssertionError("the condition never held")


def state_of(row):
    return TrialState(int(field(row, "trial_state")))


def test_a_trial_arms_then_runs_when_the_peg_leaves_the_start_hole(session):
    trial = session.apply(cmd.StartTrial(participant_seed=0, autopilot=True, max_time_s=95.0))[
        "trial_id"
    ]
    row = session.tick()
    assert state_of(row) is TrialState.ARMED and field(row, "trial_id") == trial
    assert session.apply(cmd.GetTrial())["max_time_s"] == 95.0  # the page shows this limit
    with pytest.raises(HaptwinError, match="stop it first"):
        session.apply(cmd.StartTrial(participant_seed=1))
    row = run_until(session, lambda r: state_of(r) is not TrialState.ARMED)
    assert state_of(row) is TrialState.RUNNING
    start = session.layout.at(session.layout.start_hole.xy, session.layout.start_hole.height)
    assert field(row, "x_s")[2] > start[2] - 0.01  # the peg tip is at the hole's rim
    info = session.apply(cmd.GetTrial())
    assert info["state"] == "running" and info["started_at"] == pytest.approx(field(row, "t"))
    assert field(row, "trial_clock") == 0.0  # the clock starts at the peg leaving the hole
    for _ in range(250):
        row = session.tick()
    assert field(row, "trial_clock") == pytest.approx(field(row, "t") - info["started_at"])
    assert field(row, "trial_clock") == pytest.approx(0.25, abs=0.002)
    session.apply(cmd.StopTrial("enough"))
    assert session.apply(cmd.GetTrial())["reason"] == "enough"
    with pytest.raises(HaptwinError, match="no trial is running"):
        session.apply(cmd.StopTrial())


def test_a_running_trial_is_aborted_at_its_time_limit(session):
    session.apply(cmd.StartTrial(participant_seed=0, autopilot=True, max_time_s=0.5))
    run_until(session, lambda r: state_of(r) is TrialState.RUNNING)
    started = session.trial_started_at
    row = run_until(session, lambda r: state_of(r) is not TrialState.RUNNING, 1000)
    assert state_of(row) is TrialState.ABORTED
    assert session.trial_reason == "time limit of 0.5 s"
    assert session.trial_ended_at - started == pytest.approx(0.5, abs=0.002)


def test_a_fault_on_either_arm_aborts_the_trial(session):
    session.apply(cmd.StartTrial(participant_seed=0, autopilot=True))
    session.tick()
    session.pair.slave.safety.latch(Fault.STALE_PACKET)
    row = run_until(session, lambda r: state_of(r) is not TrialState.ARMED, 5)
    assert state_of(row) is TrialState.ABORTED
    assert session.trial_reason == "fault: slave stale_packet"
    session.apply(cmd.Reset())


@pytest.mark.parametrize("limit", [0.0, -1.0, float("nan"), 4000.0])
def test_a_bad_time_limit_is_refused(limit):
    with pytest.raises(HaptwinError, match="max_time_s"):
        cmd.StartTrial(max_time_s=limit)


@pytest.mark.parametrize("fault", [Fault.ESTOP, Fault.OVERRUN])
def test_only_a_reset_clears_a_latched_stop(session, fault):
    session.apply(cmd.Reset())
    if fault is Fault.ESTOP:
        session.apply(cmd.EStop())
    else:  # what the control process does when the loop overruns
        session.pair.slave.safety.latch(fault)
    for _ in range(5):
        session.tick()
    trial_id, autopilot, seed = session.trial_id, session.autopilot, session.participant_seed
    for command in (
        cmd.StartTrial(participant_seed=seed + 1, autopilot=True),
        cmd.SetAutopilot(True),
        cmd.SetHandTarget(0.5, -0.3, 0.2),
    ):
        with pytest.raises(StopLatched, match=f"{fault.value}.* latched .* reset first") as info:
            session.apply(command)
        assert fault.value in info.value.latched
    # Nothing changed: the fault is held on its arm, no trial was armed or reseeded.
    session.tick()
    assert fault in session.pair.slave.safety.faults
    assert (session.trial_id, session.autopilot) == (trial_id, autopilot)
    assert session.participant_seed == seed
    assert fault.value in session.apply(cmd.GetTrial())["latched"]
    session.apply(cmd.SetAutopilot(False))  # switching it off moves nothing: allowed
    session.apply(cmd.Reset())
    assert session.latched == []
    assert session.apply(cmd.StartTrial(participant_seed=seed))["trial_id"] == trial_id + 1
    session.apply(cmd.StopTrial())
    session.apply(cmd.Reset())
