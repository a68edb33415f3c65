"""Trials a console left open: finalised from their streams when the next one starts.

A console that was killed (SIGKILL, a crash, a power cut) or whose finalising failed (a
full disk) leaves a trial folder with its ``log.arrows`` stream. At start-up, before
recording anything new, each such stream is finalised to Parquet like any trial: as
aborted with the reason "console stopped", unless its ``trial.json`` already says how
it ended (a recording failure, say), which is kept. The Rerun replay is not made here:
it takes a minute of CPU on a loaded machine while the new control process starts.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from haptwin.study.recording.chunk_log import StreamBatches
from haptwin.study.recording.finalize import FinishedTrial, finalize_trial
from haptwin.study.recording.recorder import CONSOLE_STOPPED, write_json
from haptwin.study.recording.recorder import sidecar as trial_sidecar

STREAM_NAME = "log.arrows"


def leftover_streams(trials_dir: Path) -> list[Path]:
    """Every trial folder under ``trials_dir`` that still holds its stream, oldest first."""
    trials_dir = Path(trials_dir)
    if not trials_dir.is_dir():
        return []
    return sorted(p.parent for p in trials_dir.glob(f"*/{STREAM_NAME}"))


def _sidecar(folder: Path) -> dict:
    try:
        body = json.loads((folder / "trial.json").read_text())
    except (OSError, ValueError):
        return {}
    return body if isinstance(body, dict) else {}


def recover(folder: Path, dt: float = 0.001) -> FinishedTrial:
    """Finalise the trial whose stream was left in ``folder``; its ``error`` says what
    failed if the stream could not be finalised (it then stays)."""
    folder = Path(folder)
    stream = folder / STREAM_NAME
    side = _sidecar(folder)
    try:
        meta = StreamBatches(stream).meta
    except Exception as exc:  # noqa: BLE001 - an unreadable stream is reported, not fatal
        meta, error = {}, f"the stream cannot be read: {exc}"
    else:
        error = ""
    ended = side.get("status") in ("completed", "aborted")
    annotation = {**(meta.get("annotation") or {}), **(side.get("annotation") or {})}
    started = meta.get("recording_started") or side.get("started_at") or time.time()
    finished = FinishedTrial(
        trial_id=int(meta.get("trial_id", side.get("trial_id", 0))),
        status=str(side["status"]) if ended else "aborted",
        reason=str(side.get("reason") or CONSOLE_STOPPED) if ended else CONSOLE_STOPPED,
        folder=folder,
        rows=0,
        lost=int(side.get("lost_rows") or 0),
        started_at=float(started),
        ended_at=float(side.get("ended_at") or time.time()),
        files={"stream": str(stream)},
        annotation=annotation,
        error=error or str(side.get("error") or ""),
    )
    finished.files_status = "failed"
    if not error:
        try:
            finalize_trial(finished, dt, replay=False)
        except Exception as exc:  # noqa: BLE001 - kept with the trial, the stream stays
            finished.error = f"finalising failed: {exc}"
        else:
            finished.files_status = "ready"
    write_json(folder / "trial.json", trial_sidecar(finished))
    return finished


def recover_all(trials_dir: Path, dt: float = 0.001) -> list[FinishedTrial]:
    """``recover`` every leftover stream under ``trials_dir``."""
    return [recover(folder, dt) for folder in leftover_streams(trials_dir)]
