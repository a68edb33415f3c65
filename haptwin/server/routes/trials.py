"""The trial routes: start (numbered by the study database when there is one), stop,
list, one trial with its recording and its folder's files, and the recorder's status."""

from __future__ import annotations

import time
from html import escape
from pathlib import Path
from urllib.parse import quote

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse, HTMLResponse

from haptwin.control.ipc import commands as cmd
from haptwin.server import schemas as s
from haptwin.server.auth import Auth
from haptwin.server.routes.errors import GUARD, HTML_PAGE, INVALID, SENDS, refusals
from haptwin.study.recording.finalize import FinishedTrial

router = APIRouter(prefix="/api", responses=refusals(GUARD))


@router.post("/trials", status_code=201, responses=refusals(SENDS))
def start_trial(body: s.TrialIn, c: Auth) -> dict:
    c.refuse_unless_recorded()  # a full disk: 503, and nothing starts
    number = c.study.service.take_trial_number() if c.study is not None else None
    if number is not None and c.recorder is not None:  # its folder is named with the seed
        c.recorder.annotate(number, {"participant_seed": body.participant_seed})
    data = c.send(
        cmd.StartTrial(
            body.participant_seed, body.autopilot, max_armed_s=body.max_armed_s, trial_id=number
        )
    )
    # Real arms have no simulated operator: their process says it ignored the flag.
    autopilot = bool(data.get("autopilot", body.autopilot))
    trial = {
        "id": data["trial_id"],
        "participant_seed": body.participant_seed,
        "autopilot": autopilot,
        "max_time_s": cmd.StartTrial.max_time_s,
        "started_at": time.time(),
    }
    c.trials[trial["id"]] = trial
    if c.recorder is not None:
        c.recorder.annotate(
            trial["id"],
            {"participant_seed": body.participant_seed, "autopilot": autopilot},
        )
    return trial


@router.post("/trials/current/stop", responses=refusals(SENDS))
def stop_trial(c: Auth, body: s.StopIn | None = None) -> s.Ack:
    return s.Ack(data=c.send(cmd.StopTrial((body or s.StopIn()).reason)))


@router.get("/trials")
def trials(c: Auth) -> list[dict]:
    return list(c.trials.values())


def _finished(c: Auth, trial_id: int) -> FinishedTrial | None:
    return c.recorder.finished.get(trial_id) if c.recorder is not None else None


@router.get(
    "/trials/{trial_id}",
    responses=refusals({**INVALID, 404: "no trial of that id", 503: "no telemetry yet"}),
)
def trial(trial_id: s.RowId, c: Auth) -> dict:
    """A trial started here, or one the recorder finished (a study trial): its state,
    and once it is finalised its reason, measures, files and folder (with links under
    ``/api/trials/{id}/folder``)."""
    finished = _finished(c, trial_id)
    if trial_id not in c.trials and finished is None:
        raise HTTPException(404, detail=f"no trial {trial_id}")
    out = dict(c.trials.get(trial_id, {"id": trial_id}))
    if c.trials and trial_id == max(c.trials):
        out["state"] = c.latest()["trial_state"]
    if finished is not None:
        out.update(
            state=finished.status,
            reason=finished.reason,
            files=finished.files,
            folder=str(finished.folder),
            measures=finished.measures,
            recorded_rows=finished.rows,
        )
    return out


def _folder_of(c: Auth, trial_id: int) -> Path:
    finished = _finished(c, trial_id)
    if finished is None or not Path(finished.folder).is_dir():
        raise HTTPException(404, detail=f"trial {trial_id} has no finished recording")
    return Path(finished.folder)


@router.get(
    "/trials/{trial_id}/folder",
    response_model=None,
    responses={**HTML_PAGE, **refusals({**INVALID, 404: "no finished recording"})},
)
def trial_folder(trial_id: s.RowId, c: Auth) -> HTMLResponse:
    """The trial's folder: where it is on disk, and a link to each of its files."""
    folder = _folder_of(c, trial_id)
    rows = "".join(
        f'<li><a href="/api/trials/{trial_id}/folder/{quote(f.name)}">{escape(f.name)}</a>'
        f" ({f.stat().st_size / 1e6:.2f} MB)</li>"
        for f in sorted(folder.iterdir())
        if f.is_file()
    )
    return HTMLResponse(
        f"<!doctype html><meta charset=utf-8><title>trial {trial_id}</title>"
        f"<h1>Trial {trial_id}</h1><p>folder <code>{escape(str(folder))}</code></p>"
        f"<ul>{rows}</ul>"
    )


@router.get(
    "/trials/{trial_id}/folder/{name}",
    responses=refusals({**INVALID, 404: "no such file in the trial's folder"}),
)
def trial_file(trial_id: s.RowId, name: str, c: Auth) -> FileResponse:
    """One file of the trial's folder, by its name (nothing outside the folder)."""
    folder = _folder_of(c, trial_id)
    files = {f.name: f for f in folder.iterdir() if f.is_file()}
    if name not in files:
        raise HTTPException(404, detail=f"trial {trial_id} has no file {name!r}")
    return FileResponse(files[name], filename=name)


@router.get("/recorder", responses=refusals({404: "no recording"}))
def recorder(c: Auth) -> dict:
    if c.recorder is None:
        raise HTTPException(404, detail="this console runs without recording")
    return c.recorder.status
