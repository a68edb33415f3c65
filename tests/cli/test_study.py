"""`haptwin study --simulated 6` and `haptwin analyze` end to end, from the command line.

The study (3 simulated participants × 3 conditions × 1 trial, in parallel; the paper's
design has 3 trials per condition, which ``haptwin study`` runs by default) takes about a
minute on a 2-core machine; it is marked slow and runs in plain ``pytest`` (CI).
"""

import csv
import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from haptwin.study.trial_log import read_log

CLI = [sys.executable, "-m", "haptwin.cli.main"]
#: Trials per condition and participant here (CI's time; the default is the paper's 3).
TRIALS = 1
#: Participants: three, each with a different condition order of the Latin square.
PEOPLE = 3


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    proc = subprocess.run(
        [
            *CLI,
            "study",
            "--simulated",
            str(PEOPLE),
            "--seed",
            "3",
            "--jobs",
            "2",
            "--trials",
            str(TRIALS),
            "--out",
            str(out),
            "--screen",
            "torque",  # the study's visibility: its torque trials watched on the screen
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=1500,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads(proc.stdout)


@pytest.mark.slow
def test_the_simulated_study_runs_every_trial_in_latin_square_order(study):
    out, summary = study
    assert summary["participants"] == PEOPLE
    assert summary["completed_trials"] + summary["aborted_trials"] == PEOPLE * 3 * TRIALS
    assert summary["completed_trials"] >= PEOPLE * 3 * TRIALS - 1, summary
    with sqlite3.connect(out / "haptwin-study.sqlite") as db:
        orders = [json.loads(r[0]) for r in db.execute("SELECT condition_order FROM participants")]
        rows = db.execute(
            "SELECT participant_id, position, condition, status, files FROM trials "
            "ORDER BY participant_id, position, attempt"
        ).fetchall()
        simulated = db.execute("SELECT COUNT(*) FROM tlx WHERE simulated = 1").fetchone()[0]
    assert len({tuple(o) for o in orders}) == PEOPLE  # each participant's own order
    for pid, order in enumerate(orders, start=1):
        mine = [r for r in rows if r[0] == pid]
        assert [r[2] for r in mine] == [c for c in order for _ in range(TRIALS)]
    # One raw TLX per participant and condition whose block completed (a form is due only
    # once every trial of its block is done).
    blocks: dict[tuple[int, str], set[str]] = {}
    for pid, _, condition, status, _ in rows:
        blocks.setdefault((pid, condition), set()).add(status)
    completed_blocks = sum(statuses == {"completed"} for statuses in blocks.values())
    assert completed_blocks >= PEOPLE * 3 - 1, blocks
    assert simulated == completed_blocks
    finished = [r for r in rows if r[3] == "completed"]
    files = json.loads(finished[0][4])
    columns, meta = read_log(files["parquet"])
    assert meta["condition"] == finished[0][2] and len(columns["t"]) > 10_000
    assert Path(files["rrd"]).stat().st_size > 100_000


@pytest.mark.slow
def test_the_study_runs_on_one_lab_and_each_trial_counts_its_place_in_the_session(study):
    out, summary = study
    with sqlite3.connect(out / "haptwin-study.sqlite") as db:
        rows = db.execute(
            "SELECT position, files FROM trials WHERE status = 'completed'"
        ).fetchall()
    assert rows
    for position, files in rows:
        _, meta = read_log(json.loads(files)["parquet"])
        spec = meta["config"]["spec"]
        # the lab's two robots (their e(q)) are the study's; each trial's sensor noise its own
        assert spec["sim"]["lab_seed"] == 3 and spec["session_trial"] == position + 1
        # the visibility of each trial's condition, in its log
        visibility = "screen" if meta["condition"] == "torque" else "direct"
        assert spec["visibility"] == meta["visibility"] == visibility
    assert len({json.loads(r[1])["parquet"] for r in rows}) == len(rows)
    variance = summary["variance"]
    assert variance["participants"] == PEOPLE and variance["between_person_cv"] > 0
    assert variance["within_person_cv"] is None  # one trial per condition: no spread to see
    assert variance["practice_per_trial"] is not None
    assert "spread and practice" in Path(summary["report"]).read_text()
    # the simulated seconds of all trials (haptwin bench's ideal speed-up): each trial
    # ran from its start to at least the peg out of the start hole
    assert summary["trials_sim_s"] > 9 * 2.0


@pytest.mark.slow
def test_the_summary_has_the_anova_and_the_means_of_every_measure(study):
    _, summary = study
    for key in ("torque_error", "completion_time", "energy"):
        m = summary["measures"][key]
        for effect in ("condition", "manipulation", "interaction"):
            assert m[effect]["F"] is not None and 0 <= m[effect]["p"] <= 1
        assert set(m["means"]) == {"none", "position", "torque"}
    # Position coupling makes the operator drag the PD's stiffness: it costs energy.
    energy = summary["measures"]["energy"]["means"]
    assert energy["position"] > energy["none"] + 0.5


@pytest.mark.slow
def test_the_report_shows_every_figure_and_table(study):
    out, summary = study
    page = Path(summary["report"]).read_text()
    figs = ("fig6_paths", "fig7_torque_error", "fig8_completion_time", "fig9_energy", "fig10_tlx")
    for fig in figs:
        assert f"{fig}.png" in page and (out / "report" / f"{fig}.svg").is_file()
    # Fig. 6 draws the logs of one participant's first trial in each condition
    assert "Participant S01" in page and "Not drawn" not in page
    for heading in ("Two-way ANOVA", "Games-Howell", "Bonferroni", "Assumptions"):
        assert heading in page
    # the simulated TLX is a placeholder: labelled, and never tested
    assert "simulated placeholder" in page and "Friedman" not in page
    assert summary["tlx"]["placeholder"] is True and summary["tlx"]["friedman"] is None


@pytest.mark.slow
def test_analyze_reads_the_study_back(study, tmp_path):
    out, summary = study
    proc = subprocess.run(
        [*CLI, "analyze", str(out), "--out", str(tmp_path), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["completed_trials"] == summary["completed_trials"]
    f = result["measures"]["energy"]["anova"]["condition"]["F"]
    assert f == pytest.approx(summary["measures"]["energy"]["condition"]["F"])
    assert (tmp_path / "report.html").is_file() and (tmp_path / "trials.csv").is_file()
    # one simulated lab: every trial's robots, their e(q), are the same two
    with (tmp_path / "trials.csv").open() as f:
        digests = {row["arm_errors"] for row in csv.DictReader(f)}
    assert len(digests) == 1 and len(digests.pop()) == 12


@pytest.mark.parametrize(
    "args, message",
    [
        (["study", "--simulated", "1"], "at least 2 participants"),
        (["study", "--simulated", "3", "--jobs", "0"], "jobs"),
        (["study", "--simulated", "3", "--screen", "torque,telepathy"], "condition"),
        (["analyze", "/nonexistent/study"], "no study database"),
    ],
)
def test_bad_arguments_are_refused_with_a_message(args, message, tmp_path):
    proc = subprocess.run(
        [*CLI, *args, *(["--out", str(tmp_path)] if args[0] == "study" else [])],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert not list(tmp_path.iterdir())  # nothing was created
