"""`haptwin trial` end to end, one whole trial per condition, from the command line."""

import json
import subprocess
import sys

import numpy as np
import pytest

from haptwin.control.ipc.lab_link import Phase
from haptwin.control.ipc.layout import TrialState
from haptwin.sim.participant import Participant
from haptwin.study.measures import trial_measures
from haptwin.study.trial_log import LogError, read_log


@pytest.fixture(scope="module", params=["none", "position", "torque"])
def trial(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "haptwin.cli.main",
            "trial",
            "--condition",
            request.param,
            "--seed",
            "1",
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return proc, json.loads(proc.stdout)


def test_the_trial_completes_and_prints_one_json_object(trial):
    proc, result = trial
    assert proc.returncode == 0, result["reason"]
    assert result["completed"] is True and result["reason"] == "completed"
    for key in ("torque_error_nm", "energy_j"):
        assert set(result[key]) == {"all", "fine", "gross"}
    for name in ("left_start_hole", "peg_at_puck_bottom", "puck_at_goal", "peg_at_finish_bottom"):
        assert result["milestones"][name] is not None  # each judged on the simulation
    m = result["milestones"]
    assert (
        m["left_start_hole"]
        < m["peg_at_puck_bottom"]
        < m["puck_at_goal"]
        < m["peg_at_finish_bottom"]
    )
    assert result["completion_time_s"] < 90.0
    assert result["realtime_factor"] > 0
    assert result["direction"] == "forward"


def test_the_slave_meets_the_task_with_the_forces_people_press_with(trial):
    # The participant presses pegs home with 4-10 N and keeps the peg down in the puck
    # (sim.participant): the slave's peg meets the hole bottoms with newtons, within
    # what people produce (up to 16.5-100 N controllable, Tan et al. 1994), not the
    # half newton of a touch. Sliding, participant 1 (the seed's) presses the peg down
    # on the puck's floor with f = 2.97 N: the peg reaches that press, and on average it
    # carries at least the friction of a puck so pressed, μ (m g + f) =
    # 0.3 · (0.15 kg · 9.81 m/s² + 2.97 N) = 1.33 N (three times the puck's own 0.44 N).
    _, result = trial
    press = Participant.draw(1).slide_press
    assert press == pytest.approx(2.97, abs=0.01)
    c = result["contact_force_n"]
    assert set(c) == {"insert", "slide", "transfer"}
    assert 1.0 <= c["insert"]["mean"] <= c["insert"]["p95"] <= 100.0
    assert c["insert"]["contact_s"] > 0.2  # held, not a first touch
    assert c["slide"]["mean"] >= 0.3 * (0.15 * 9.81 + press)
    assert c["slide"]["p95"] >= press
    assert c["slide"]["contact_s"] > 2.0
    assert result["fixture_active_s"] <= result["fixture_in_reach_s"]
    if result["condition"] == "none":  # the field is computed but never rendered
        assert result["fixture_active_s"] == 0.0 == result["fixture_impulse_ns"]


def again_time(columns):
    return trial_measures(columns, 0.001)["time_s"]["all"]


def test_the_log_has_one_row_per_tick_and_reproduces_the_measures(trial):
    _, result = trial
    columns, meta = read_log(result["log"])
    # The clock runs from the peg leaving the start hole to the finish hole's bottom.
    running = columns["trial_state"] == TrialState.RUNNING
    assert abs(running.sum() - result["completion_time_s"] * 1000) <= 1
    m = result["milestones"]
    expected = m["peg_at_finish_bottom"] - m["left_start_hole"]
    assert result["completion_time_s"] == pytest.approx(expected, abs=0.002)
    assert again_time(columns) == pytest.approx(result["time_s"]["all"])
    assert len(columns["t"]) == result["ticks"]
    np.testing.assert_allclose(np.diff(columns["t"]), 0.001, atol=1e-9)
    again = trial_measures(columns, 0.001)
    assert again["torque_error_nm"] == pytest.approx(result["torque_error_nm"])
    assert again["energy_j"] == pytest.approx(result["energy_j"])
    assert again["energy_true_j"] == pytest.approx(result["energy_true_j"])
    # eq. 7 by hand from the log's master τ_J − g and q̇, on the trial's clock: the
    # person's work, positive
    on = columns["trial_state"] == TrialState.RUNNING
    tau = np.column_stack([columns[f"tau_ext_m_{j}"] for j in range(7)])[on]
    dq = np.column_stack([columns[f"dq_m_{j}"] for j in range(7)])[on]
    by_hand = -float(np.sum(tau * dq)) * 0.001
    assert result["energy_j"]["all"] == pytest.approx(by_hand)
    assert by_hand > 0
    for phase, stats in result["contact_force_n"].items():
        assert again["contact_force_n"][phase] == pytest.approx(stats)
    assert meta["config"]["spec"]["direction"] == "forward"
    assert meta["config"]["spec"]["condition"] == result["condition"]
    assert meta["config"]["coupling_run"]["torque"]["calibrated"] is True
    assert "software_version" in meta


def test_no_feedback_means_no_master_command(trial):
    _, result = trial
    columns, _ = read_log(result["log"])
    # the master holds still with a joint PD through the start-up (the first few ticks,
    # both arms placed at the neutral pose: nothing to move, the wait, the slave's align
    # walk, the master following it into coupling); the condition acts once coupled
    coupled = columns["phase_m"] == Phase.COUPLED
    assert coupled[0] == 0 and 0 < np.argmax(coupled) <= 8 and coupled[np.argmax(coupled) :].all()
    commands = np.column_stack([columns[f"tau_cmd_m_{j}"] for j in range(7)])[coupled]
    if result["condition"] == "none":
        assert not commands.any()
    else:
        assert np.abs(commands).max() > 0.1


def test_a_missing_log_is_a_clear_error(tmp_path):
    with pytest.raises(LogError, match="no trial log"):
        read_log(tmp_path / "absent.parquet")
