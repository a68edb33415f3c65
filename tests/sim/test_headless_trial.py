"""Trials that end early: the reasons and the data kept."""

import numpy as np
import pytest

from haptwin.sim import operator as operator_module
from haptwin.sim.headless_trial import TrialSpec, run_trial


def test_a_time_limit_ends_the_trial_with_a_reason_and_keeps_every_tick():
    outcome, record = run_trial(TrialSpec(condition="position", max_time=1.5))
    assert not outcome.completed
    assert outcome.reason.startswith("time limit")
    assert record.rows == outcome.ticks == 1501
    t = record.columns()["t"]
    np.testing.assert_allclose(np.diff(t), 0.001, atol=1e-9)


def test_a_segment_timeout_gives_up_with_the_segment_named():
    outcome, _ = run_trial(TrialSpec(condition="none", segment_timeout=0.5, max_time=5.0))
    assert not outcome.completed
    assert "timeout in lift_start" in outcome.reason


def test_an_interrupted_trial_keeps_what_it_recorded(monkeypatch):
    real_step = operator_module.SimulatedOperator.step
    calls = {"n": 0}

    def step(self, master, view):
        calls["n"] += 1
        if calls["n"] > 700:
            raise KeyboardInterrupt
        return real_step(self, master, view)

    monkeypatch.setattr(operator_module.SimulatedOperator, "step", step)
    outcome, record = run_trial(TrialSpec(condition="torque"))
    assert outcome.reason.startswith("interrupted")
    # the start-up ticks first (both arms placed at the neutral pose: nothing to move, the
    # wait for the other arm, the walk's two path samples checked, one per tick, its
    # arrival at once, the master following the slave into coupling), then the hands' 700
    assert record.rows == 7 + 700


def test_bad_specs_are_refused():
    with pytest.raises(ValueError, match="condition"):
        TrialSpec(condition="bogus")
    with pytest.raises(ValueError, match="seed"):
        TrialSpec(seed=-1)


def test_a_trial_going_back_starts_in_the_finish_hole_and_says_so():
    spec = TrialSpec(condition="none", max_time=0.2, direction="back")
    assert spec.direction == "back"
    outcome, record = run_trial(spec)
    c = record.columns()
    layout = spec.sim.scene.layout
    # The peg starts in the layout's finish hole, and the puck at its goal.
    np.testing.assert_allclose([c["x_s_0"][0], c["x_s_1"][0]], layout.finish_hole.xy, atol=2e-3)
    np.testing.assert_allclose(outcome.puck_final[:2], layout.puck.goal_xy, atol=2e-3)
    with pytest.raises(ValueError, match="direction"):
        TrialSpec(direction="up")


@pytest.mark.slow
def test_a_peg_that_friction_stops_part_way_down_a_hole_is_pushed_to_the_bottom():
    """Under joint torque coupling the slave's joint friction can stop the peg a few
    millimetres above a hole's bottom while the hand presses its intended force past the
    plan; the person sees it is not down and keeps pushing (``sim.operator``). This
    participant's peg stopped 3.4 mm above the puck's floor until the segment timed out
    while the vertical correction only leaked inside a hole."""
    outcome, _ = run_trial(TrialSpec(condition="torque", seed=2, participant_seed=2))
    assert outcome.completed, outcome.reason
    assert outcome.milestones["peg_at_puck_bottom"] is not None


def test_a_driver_that_fails_mid_trial_stops_both_arms_and_the_trial_keeps_its_rows(
    monkeypatch,
):
    from haptwin.control.arm.stop_ramp import STOP_TICKS
    from haptwin.control.limits import TorqueLimits
    from haptwin.sim.session import SimSession

    real_tick = SimSession.tick
    seen = {"ticks": 0, "master_dq": []}

    def tick(self):
        seen["ticks"] += 1
        if seen["ticks"] == 3000:  # well into the trial: the slave's robot fails
            self.world.slave.fail()
        row = real_tick(self)
        if seen["ticks"] > 3000:
            seen["master_dq"].append(np.abs(self.world.master.read().dq).max())
        return row

    monkeypatch.setattr(SimSession, "tick", tick)
    outcome, record = run_trial(TrialSpec(condition="torque", max_time=6.0))
    assert not outcome.completed
    # the slave's loop latches arm_fault on its robot's error; the master stops with it
    assert outcome.reason == "slave reflex: communication_constraints_violation"
    columns = record.columns()
    # nothing lost, and the damped-stop ramp's ticks recorded after it
    assert record.rows == outcome.ticks and record.rows >= 3000 + STOP_TICKS
    faults_m = columns["faults_m"][3001:]
    assert np.all(faults_m > 0)  # the master's peer_fault, latched, from the next tick
    limits = np.asarray(TorqueLimits().tau_max)
    tau = np.column_stack([columns[f"tau_cmd_m_{j}"] for j in range(7)])
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= limits + 1e-9)
    assert seen["master_dq"][-1] < 0.05  # the damped stop brought the master to rest


def test_a_stop_that_latches_mid_trial_ends_it_through_the_ramp_not_a_segment_timeout(
    monkeypatch,
):
    from haptwin.control.arm.stop_ramp import STOP_TICKS
    from haptwin.sim.session import SimSession

    real_tick = SimSession.tick
    seen = {"ticks": 0}

    def tick(self):
        seen["ticks"] += 1
        if seen["ticks"] == 3000:  # well into the trial: the link goes silent for 5 s
            self.pair.link_outage(5.0)
        return real_tick(self)

    monkeypatch.setattr(SimSession, "tick", tick)
    outcome, record = run_trial(TrialSpec(condition="torque", max_time=30.0))
    assert not outcome.completed
    assert outcome.reason.startswith("aborted: fault:") and "stale_packet" in outcome.reason
    # the watchdog's wait, then the damped-stop ramp (at most its wait for rest), and
    # not the 25 s a segment would take to time out
    assert 3000 + STOP_TICKS <= record.rows == outcome.ticks <= 3000 + STOP_TICKS + 2100
    columns = record.columns()
    assert np.all(columns["faults_m"][-100:] > 0) and np.all(columns["faults_s"][-100:] > 0)
