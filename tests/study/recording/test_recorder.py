"""The trial recorder against a real control process (batch pacing: simulated time as
fast as the machine allows, the same loop otherwise)."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import TrialState
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.study.measures import trial_measures
from haptwin.study.recording.recorder import RECORDER_FIFO, RECORDER_NICE, TrialRecorder
from haptwin.study.trial_log import read_log

from .full_disk import opener

BATCH = ProcessConfig(live=False, realtime_priority=False)


@pytest.fixture(scope="module")
def supervisor():
    with ControlSupervisor(BATCH) as sup:
        yield sup


@pytest.fixture
def recorder(supervisor, tmp_path):
    rec = TrialRecorder(supervisor, tmp_path).start()
    yield rec
    rec.stop()
    try:
        supervisor.send(cmd.StopTrial("test cleanup"))
    except Exception:  # noqa: BLE001 - no trial running
        pass


def start(supervisor, recorder, **annotation):
    # Tests share the control process: an e-stop latched by one stays until a reset.
    supervisor.send(cmd.Reset())
    trial_id = supervisor.send(cmd.StartTrial(participant_seed=0, autopilot=True)).data["trial_id"]
    recorder.annotate(trial_id, annotation)
    return trial_id


def wait_rows(recorder, n, timeout=60):
    deadline = time.monotonic() + timeout
    while recorder.status["synced_rows"] < n:
        assert time.monotonic() < deadline, recorder.status
        time.sleep(0.01)


def assert_one_trial_without_gaps(columns, trial_id):
    assert set(np.unique(columns["trial_id"])) == {trial_id}
    np.testing.assert_array_equal(np.diff(columns["tick"]), 1)  # every tick, in order
    np.testing.assert_allclose(np.diff(columns["t"]), 0.001, atol=1e-9)


def test_a_completed_trial_is_recorded_tick_by_tick_and_finalised(supervisor, recorder):
    trial_id = start(supervisor, recorder, study_trial_id=12)
    done = recorder.wait_finished(trial_id, timeout=180)
    assert (done.status, done.reason, done.lost, done.error) == ("completed", "completed", 0, "")
    columns, meta = read_log(done.files["parquet"])
    assert len(columns["t"]) == done.rows
    assert_one_trial_without_gaps(columns, trial_id)
    states = columns["trial_state"]
    assert states[0] == TrialState.ARMED and states[-1] == TrialState.COMPLETED
    assert (states == TrialState.COMPLETED).sum() == 1  # ends at the completing tick
    assert meta["annotation"]["study_trial_id"] == 12 and meta["software_version"]
    config = meta["annotation"]["process_config"]
    assert config["coupling"]["condition"] == "torque" and config["live"] is False
    again = trial_measures(columns, 0.001)
    for key in ("torque_error_nm", "time_s", "energy_j"):
        assert meta["measures"][key] == pytest.approx(again[key])
    assert not Path(done.folder, "log.arrows").exists()  # the stream gave way to Parquet
    assert Path(done.files["rrd"]).stat().st_size > 100_000
    sidecar = json.loads(Path(done.folder, "trial.json").read_text())
    assert sidecar["status"] == "completed" and sidecar["files"] == done.files


def test_the_recorder_thread_runs_above_the_machine_and_below_the_loop(recorder):
    deadline = time.monotonic() + 10
    while recorder.priority == "normal" and time.monotonic() < deadline:
        time.sleep(0.01)
    got = recorder.status["priority"]
    if os.geteuid() == 0:  # root, as here and in CI: SCHED_FIFO, below the loop's 50
        assert got == f"fifo {RECORDER_FIFO}" and 0 < RECORDER_FIFO < 50
        tid = recorder._thread.native_id
        assert os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
        assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the thread alone
    else:
        assert got in (f"nice {RECORDER_NICE}", "normal")


@pytest.mark.parametrize(
    "command, reason",
    [
        (cmd.StopTrial("participant asked to stop"), "participant asked to stop"),
        (cmd.EStop(), "e-stop"),
    ],
)
def test_stop_and_estop_abort_with_their_reason_and_keep_the_ticks(
    supervisor, recorder, command, reason
):
    trial_id = start(supervisor, recorder)
    wait_rows(recorder, 1500)
    supervisor.send(command)
    done = recorder.wait_finished(trial_id)
    assert (done.status, done.reason) == ("aborted", reason)
    columns, meta = read_log(done.files["parquet"])
    assert len(columns["t"]) >= 1500 and columns["trial_state"][-1] == TrialState.ABORTED
    assert_one_trial_without_gaps(columns, trial_id)
    assert meta["reason"] == reason
    supervisor.send(cmd.Reset())


def test_a_full_disk_aborts_the_trial_and_keeps_what_was_written(supervisor, tmp_path):
    rec = TrialRecorder(supervisor, tmp_path, opener=opener(room=2_000_000)).start()
    try:
        trial_id = start(supervisor, rec)
        done = rec.wait_finished(trial_id)
    finally:
        rec.stop()
    assert done.status == "aborted"
    assert "recording failed" in done.reason and "No space left on device" in done.reason
    # The control process was told: its trial ended aborted with the same reason.
    info = supervisor.send(cmd.GetTrial()).data
    assert info["trial_id"] == trial_id and info["state"] == "aborted"
    assert "No space left" in info["reason"]
    # What was synced is kept: finalised to Parquet where there is room (here: the disk
    # that filled up is the stream's), else left as the stream.
    columns, _ = read_log(done.files.get("parquet") or done.files["stream"])
    assert 0 < len(columns["t"]) == done.rows < 2_000_000 / 1000
    assert_one_trial_without_gaps(columns, trial_id)


def test_a_lapped_recorder_is_a_reported_fault(supervisor, tmp_path):
    rec = TrialRecorder(supervisor, tmp_path)  # polled by hand: it falls behind on purpose
    trial_id = start(supervisor, rec)
    time.sleep(0.2)
    rec.poll_once()
    assert rec.status["recording"]
    deadline = time.monotonic() + 120
    while rec.reader.ring.published - rec.reader.cursor <= rec.reader.ring.capacity:
        assert time.monotonic() < deadline  # batch speed laps the ring within seconds
        time.sleep(0.2)
    rec.poll_once()
    deadline = time.monotonic() + 30
    while trial_id not in rec.finished:
        rec.poll_once()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    rec.stop()
    done = rec.finished[trial_id]
    assert done.status == "aborted" and "lost" in done.reason and done.lost > 0
    supervisor.send(cmd.Reset())


def test_sigkill_of_the_control_process_mid_trial_keeps_the_log(tmp_path):
    with ControlSupervisor(BATCH) as sup:
        rec = TrialRecorder(sup, tmp_path).start()
        trial_id = start(sup, rec)
        wait_rows(rec, 2000)
        os.kill(sup.process.pid, signal.SIGKILL)
        done = rec.wait_finished(trial_id)
        rec.stop()
    # the supervisor's words: which process, and how it ended
    assert done.status == "aborted", done
    assert "control process is not running (exit code -9)" in done.reason, done.reason
    columns, _ = read_log(done.files["parquet"])
    assert len(columns["t"]) == done.rows >= 2000
    assert_one_trial_without_gaps(columns, trial_id)


def test_a_ring_released_under_the_recorder_ends_its_trial_and_its_thread_cleanly(
    tmp_path, monkeypatch
):
    """The supervisor stopped while the console still runs: the recorder's next poll
    meets a released ring. The trial ends aborted with its rows; the thread ends quietly
    (before, it died on a TypeError)."""
    crashes = []
    monkeypatch.setattr(threading, "excepthook", crashes.append)
    sup = ControlSupervisor(BATCH)
    sup.start()
    rec = TrialRecorder(sup, tmp_path)
    trial_id = start(sup, rec)
    time.sleep(0.3)
    rec.poll_once()  # the trial is open
    sup.send(cmd.EStop())  # hold the arms; the trial's abort row is not polled yet
    sup.stop()
    assert sup.ring is None
    rec.poll_once()  # what the thread does next
    done = rec.wait_finished(trial_id)
    rec.start()  # a thread started on a released ring ends at once
    rec._thread.join(5)
    assert not rec._thread.is_alive() and not crashes
    rec.stop()
    assert done.status == "aborted" and "control process stopped" in done.reason
    columns, _ = read_log(done.files["parquet"])
    assert len(columns["t"]) == done.rows > 0
    assert_one_trial_without_gaps(columns, trial_id)


def test_sigkill_of_the_console_mid_trial_leaves_a_readable_log(tmp_path):
    script = Path(__file__).with_name("kill_me.py")
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).parents[3],
    )
    try:
        control_pid, stream, synced, worker_pid = proc.stdout.readline().split()
        time.sleep(0.3)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        proc.kill()
    try:
        os.kill(int(control_pid), signal.SIGKILL)  # it would stop itself: console lost
    except ProcessLookupError:
        pass
    columns, meta = read_log(Path(stream))
    assert len(columns["t"]) >= int(synced)
    assert_one_trial_without_gaps(columns, int(meta["trial_id"]))
    # the console's finalising worker does not outlive it
    deadline = time.monotonic() + 30
    while Path(f"/proc/{worker_pid}").exists() and _alive(int(worker_pid)):
        assert time.monotonic() < deadline, f"finalising worker {worker_pid} outlived its console"
        time.sleep(0.1)


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie awaiting its reaper counts as gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False
