"""One console per data folder, trial folders that cannot collide, finalising in row
groups rather than in memory, and leftover streams recovered at start-up."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from haptwin.control.ipc.layout import WIDTH, TrialState, column_names
from haptwin.control.ipc.ring import TelemetryReader, TelemetryRing
from haptwin.runtime.process import ProcessConfig
from haptwin.server.app import Console
from haptwin.study.db import DB_NAME
from haptwin.study.measures import trial_measures
from haptwin.study.recording.chunk_log import ChunkLog
from haptwin.study.recording.data_lock import DataInUse, lock_data
from haptwin.study.recording.finalize import ROW_GROUP_ROWS, finalize_trial
from haptwin.study.recording.reconcile import leftover_streams, recover
from haptwin.study.recording.recorder import FinishedTrial, TrialRecorder
from haptwin.study.trial_log import read_log

HOLD = """
import sys, time
from pathlib import Path
from haptwin.study.recording.data_lock import lock_data
lock = lock_data(Path(sys.argv[1]), Path(sys.argv[1]) / "haptwin-study.sqlite")
print("locked", flush=True)
time.sleep(300)
"""


def test_a_second_console_on_a_data_folder_is_refused_naming_the_holder(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(DataInUse, match=f"pid {holder.pid} "):
            lock_data(tmp_path, tmp_path / DB_NAME)
        # The console refuses before it opens the database or records anything.
        with pytest.raises(DataInUse, match=f"data folder {tmp_path} is in use by haptwin pid"):
            Console(object(), "token", None, data_dir=tmp_path)
        assert not (tmp_path / DB_NAME).exists() and not (tmp_path / "trials").exists()
        # Another database elsewhere does not lift the folder's lock, and vice versa.
        with pytest.raises(DataInUse, match="data folder"):
            lock_data(tmp_path, tmp_path / "other" / DB_NAME)
        with pytest.raises(DataInUse, match="study database"):
            lock_data(tmp_path / "other", tmp_path / DB_NAME)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(10)
    lock = lock_data(tmp_path, tmp_path / DB_NAME)  # a killed holder leaves no stale lock
    lock.release()


class _Telemetry:
    """What ``TrialRecorder`` needs of a supervisor, without a control process."""

    def __init__(self) -> None:
        self.config = ProcessConfig()
        self.ring = TelemetryRing.create(capacity=16)

    def reader(self) -> TelemetryReader:
        return TelemetryReader(self.ring)


def test_trial_folders_are_unique_by_construction(tmp_path):
    telemetry = _Telemetry()
    try:
        one, two = TrialRecorder(telemetry, tmp_path), TrialRecorder(telemetry, tmp_path)
        # Two consoles' trial 1 in the same second: different folders.
        a, b = one.annotate(1, {}), two.annotate(1, {})
        assert a != b and a.parent == b.parent == tmp_path
        assert one.annotate(1, {"x": 1}) == a  # the same trial keeps its folder
        assert "trial0001" in a.name
    finally:
        telemetry.ring.close()


def write_stream(path: Path, rows: int, per_flush: int = 1000) -> np.ndarray:
    rng = np.random.default_rng(5)
    table = rng.normal(0.0, 0.1, (rows, WIDTH))
    names = column_names()
    table[:, names.index("t")] = np.arange(rows) * 0.001
    table[:, names.index("tick")] = np.arange(rows)
    table[:, names.index("trial_id")] = 7
    table[:, names.index("trial_state")] = TrialState.RUNNING
    table[:, names.index("fine")] = np.arange(rows) % 2
    log = ChunkLog(path, {"trial_id": 7, "recording_started": 1.0})
    for start in range(0, rows, per_flush):
        log.append(table[start : start + per_flush])
        log.flush()
    return table  # not closed: what a killed console leaves


def test_finalising_copies_the_stream_in_row_groups_not_whole(tmp_path):
    rows = 40_000
    table = write_stream(tmp_path / "log.arrows", rows)
    finished = FinishedTrial(
        7,
        "aborted",
        "stopped",
        tmp_path,
        rows,
        0,
        0.0,
        1.0,
        files={"stream": str(tmp_path / "log.arrows")},
    )
    finalize_trial(finished, 0.001)
    parquet = pq.ParquetFile(finished.files["parquet"])
    groups = [parquet.metadata.row_group(i).num_rows for i in range(parquet.num_row_groups)]
    assert sum(groups) == rows and len(groups) == 3  # 17 + 17 + 6 flushes of 1000 rows
    assert max(groups) <= ROW_GROUP_ROWS + 1000
    columns, meta = read_log(finished.files["parquet"])
    np.testing.assert_array_equal(np.column_stack([columns[n] for n in column_names()]), table)
    full = {n: table[:, i] for i, n in enumerate(column_names())}
    expected = trial_measures(full, 0.001)
    assert meta["measures"]["time_s"] == pytest.approx(expected["time_s"])
    assert meta["measures"]["energy_j"] == pytest.approx(expected["energy_j"])
    assert meta["reason"] == "stopped" and finished.rows == rows
    assert not (tmp_path / "log.arrows").exists() and Path(finished.files["rrd"]).is_file()


def test_a_leftover_stream_is_recovered_as_aborted_console_stopped(tmp_path):
    folder = tmp_path / "trials" / "20260101-000000-trial0007-abc"
    folder.mkdir(parents=True)
    table = write_stream(folder / "log.arrows", 3000)
    (folder / "trial.json").write_text(
        json.dumps({"status": "recording", "annotation": {"study_trial_id": 4}})
    )
    assert leftover_streams(tmp_path / "trials") == [folder]
    done = recover(folder)
    assert (done.status, done.reason, done.rows, done.error) == (
        "aborted",
        "console stopped",
        3000,
        "",
    )
    assert done.annotation["study_trial_id"] == 4 and done.trial_id == 7
    columns, meta = read_log(done.files["parquet"])
    np.testing.assert_array_equal(columns["tick"], table[:, column_names().index("tick")])
    assert json.loads((folder / "trial.json").read_text())["status"] == "aborted"
    assert leftover_streams(tmp_path / "trials") == []


def test_a_leftover_stream_keeps_the_end_its_recorder_wrote(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    write_stream(folder / "log.arrows", 2000)
    (folder / "trial.json").write_text(
        json.dumps(
            {
                "status": "aborted",
                "reason": "recording failed: No space left on device",
                "annotation": {"study_trial_id": 9},
                "ended_at": time.time(),
            }
        )
    )
    done = recover(folder)
    assert (done.status, done.reason) == ("aborted", "recording failed: No space left on device")
    assert read_log(done.files["parquet"])[1]["reason"] == done.reason
