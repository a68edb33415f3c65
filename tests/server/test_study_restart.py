"""A study trial ends in the database whatever stops it: the console killed (SIGKILL),
terminated (SIGTERM), a full disk, a reset mid-trial. Each test runs ``haptwin up`` as a
real process, stops the trial its way, starts ``haptwin up`` again on the same data and
checks that the trial is aborted with its reason, that its rows are in Parquet, and
that the participant's next trial runs."""

from __future__ import annotations

import errno
import shutil
import signal
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from haptwin.study.trial_log import read_log

from .console_proc import UpProcess

pytestmark = pytest.mark.slow


def study_with_participant(up: UpProcess) -> int:
    study = up.ok("POST", "/api/studies", {"name": "restart", "trials_per_condition": 1})
    person = up.ok("POST", f"/api/studies/{study['id']}/participants", {"code": "P01"})
    return person["id"]


def start_recorded_trial(up: UpProcess, participant: int, rows: int = 1500) -> dict:
    """Next trial (autopilot), once its recorder has synced ``rows`` rows."""
    trial = up.ok("POST", f"/api/participants/{participant}/next-trial", {"autopilot": True})
    up.wait(
        lambda: up.ok("GET", "/api/recorder")["synced_rows"] >= rows,
        f"{rows} rows of trial {trial['id']} recorded",
    )
    return trial


def check_after_restart(
    up: UpProcess, trial_id: int, participant: int, reason: str, seen=Path
) -> None:
    """The trial ended aborted with ``reason``, its rows are in Parquet, and the
    participant's next trial runs (its recorder syncs rows). ``seen`` maps the
    console's paths to this process's."""
    trial = up.ok("GET", f"/api/study-trials/{trial_id}")
    assert trial["status"] == "aborted", trial
    assert reason in trial["reason"], trial
    assert trial["events"][-1]["to_status"] == "aborted"
    columns, meta = read_log(seen(trial["files"]["parquet"]))
    assert len(columns["t"]) > 1000
    assert set(np.unique(columns["trial_id"])) == {trial["control_trial_id"]}
    np.testing.assert_array_equal(np.diff(columns["tick"]), 1)
    assert meta["annotation"]["study_trial_id"] == trial_id
    nxt = start_recorded_trial(up, participant, rows=200)
    assert nxt["id"] != trial_id and nxt["status"] == "armed"
    assert nxt["attempt"] == trial["attempt"] + 1  # the aborted slot is run again
    up.ok("POST", f"/api/study-trials/{nxt['id']}/abort", {"reason": "test over"})


@pytest.mark.chaos
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["sigkill", "sigterm"])
def test_a_console_stopped_mid_trial_is_reconciled_at_the_next_start(tmp_path, sig):
    up = UpProcess(tmp_path)
    try:
        participant = study_with_participant(up)
        trial = start_recorded_trial(up, participant)
        up.stop(sig)
    finally:
        up.close()
    again = UpProcess(tmp_path)
    try:
        check_after_restart(again, trial["id"], participant, "console stopped")
    finally:
        again.close()


def test_a_reset_mid_trial_aborts_it_with_the_reason_reset(tmp_path):
    up = UpProcess(tmp_path)
    try:
        participant = study_with_participant(up)
        trial = start_recorded_trial(up, participant)
        up.ok("POST", "/api/reset")
        ended = up.wait(
            lambda: (
                (t := up.ok("GET", f"/api/study-trials/{trial['id']}"))["status"] == "aborted" and t
            ),
            "the reset trial aborted in the database",
        )
        assert ended["reason"] == "reset"
        rows = up.ok("GET", "/api/recorder")
        assert not rows["recording"]  # nothing is recorded after the reset
        up.stop(signal.SIGTERM)
    finally:
        up.close()
    again = UpProcess(tmp_path)
    try:
        check_after_restart(again, trial["id"], participant, "reset")
    finally:
        again.close()


def fill(folder: Path) -> Path:
    """Write ``folder/filler`` until the file system is full."""
    filler = folder / "filler"
    block = b"\0" * (1 << 20)
    with open(filler, "wb") as f:
        try:
            while True:
                f.write(block)
                f.flush()
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    return filler


@contextmanager
def small_disk(tmp_path: Path) -> Iterator[tuple[Path, Path, tuple[str, ...]]]:
    """A real, small file system (48 MB tmpfs) for ``tmp_path/data``, in a private mount
    namespace: (the data folder as the console sees it, the same folder as this process
    sees it, the prefix that runs a command inside the namespace)."""
    data = tmp_path / "data"
    data.mkdir()
    holder = subprocess.Popen(
        [
            "unshare",
            "-m",
            "--propagation",
            "private",
            "sh",
            "-c",
            f"mount -t tmpfs -o size=48m tmpfs {data} && echo mounted && exec sleep 900",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        if holder.stdout.readline().strip() != "mounted":
            pytest.skip("cannot mount a tmpfs in a private mount namespace here")
        inside = Path(f"/proc/{holder.pid}/root") / data.relative_to("/")
        yield data, inside, ("nsenter", "-t", str(holder.pid), "-m", "--")
    finally:
        holder.kill()
        holder.wait(10)


needs_unshare = pytest.mark.skipif(
    shutil.which("unshare") is None, reason="needs unshare and nsenter"
)


@pytest.mark.chaos
@needs_unshare
def test_a_full_disk_mid_trial_is_reported_and_the_trial_ends_in_the_database(tmp_path):
    with small_disk(tmp_path) as (data, inside, prefix):
        up = UpProcess(data, prefix)
        try:
            participant = study_with_participant(up)
            trial = start_recorded_trial(up, participant)
            filler = fill(inside)
            ended = up.wait(
                lambda: not up.ok("GET", "/api/recorder")["recording"],
                "the recorder gave up on the full disk",
            )
            assert ended
            health = up.ok("GET", "/api/health")
            assert health["storage"]["ok"] is False
            assert "No space left on device" in health["storage"]["error"]
            filler.unlink()  # the experimenter makes room
            up.ok("GET", "/api/health")  # the end not yet written is written now
            up.stop(signal.SIGKILL)
        finally:
            up.close()
        again = UpProcess(data, prefix)
        try:
            check_after_restart(
                again,
                trial["id"],
                participant,
                "No space left on device",
                seen=lambda p: inside.parent / Path(p).relative_to(data.parent),
            )
            assert again.ok("GET", "/api/health")["storage"] == {"ok": True, "error": ""}
        finally:
            again.close()


@pytest.mark.chaos
@needs_unshare
def test_full_disk_recovers_without_a_restart_once_room_is_made(tmp_path):
    """While the disk is full every write is a 503 and changes nothing; once room is
    made the end not yet written is written, the files are finalised, health clears and
    the participant's next trial runs, all in the same console."""
    with small_disk(tmp_path) as (data, inside, prefix):
        seen = lambda p: inside.parent / Path(p).relative_to(data.parent)  # noqa: E731
        up = UpProcess(data, prefix)
        try:
            participant = study_with_participant(up)
            trial = start_recorded_trial(up, participant)
            filler = fill(inside)
            up.wait(
                lambda: not up.ok("GET", "/api/recorder")["recording"],
                "the recorder gave up on the full disk",
            )
            health = up.ok("GET", "/api/health")
            assert health["ok"] is False and "No space left" in health["storage"]["error"]
            before = up.ok("GET", "/api/studies/1/trials")
            for method, path, body in (
                ("POST", "/api/trials", {"autopilot": True}),
                ("POST", f"/api/participants/{participant}/next-trial", {"autopilot": True}),
                ("POST", "/api/studies", {"name": "another"}),
            ):
                r = up.call(method, path, body)
                assert r.status_code == 503, (path, r.status_code, r.text)
                assert isinstance(r.json()["detail"], str) and r.json()["detail"]
            state = up.ok("GET", "/api/state")["trial_state"]
            assert state not in ("armed", "running")  # nothing started
            assert up.ok("GET", "/api/studies/1/trials") == before
            filler.unlink()  # the experimenter makes room
            up.wait(
                lambda: up.ok("GET", "/api/health")["storage"] == {"ok": True, "error": ""},
                "health clears once the disk has room",
            )
            ended = up.wait(
                lambda: (
                    (t := up.ok("GET", f"/api/study-trials/{trial['id']}"))["files_status"]
                    == "ready"
                    and t
                ),
                "the trial's files finalised",
            )
            assert ended["status"] == "aborted", ended
            assert "No space left on device" in ended["reason"], ended
            columns, meta = read_log(seen(ended["files"]["parquet"]))
            assert len(columns["t"]) > 1000
            np.testing.assert_array_equal(np.diff(columns["tick"]), 1)
            assert meta["annotation"]["study_trial_id"] == trial["id"]
            nxt = start_recorded_trial(up, participant, rows=200)  # no longer blocked
            assert nxt["id"] != trial["id"] and nxt["attempt"] == trial["attempt"] + 1
            up.ok("POST", f"/api/study-trials/{nxt['id']}/abort", {"reason": "test over"})
            up.stop(signal.SIGTERM)
        finally:
            up.close()
