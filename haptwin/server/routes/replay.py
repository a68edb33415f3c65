"""Replays in the page: a trial's recording (``replay.rrd``) in Rerun's web viewer.

- ``GET /replay/trials/{id}``: the trial the console numbered ``id`` (a console trial
  of this run, or the study trial of that number), for the console page to link to;
- ``GET /replay/study-trials/{id}``: a study trial, for the study page.

Each answers with a redirect to the viewer (``/replay/viewer/?url=…``) that opens the
trial's ``…/replay.rrd``, served from the same origin. All of it needs the console's
token (the page's cookie, or ``Authorization: Bearer``): ``server.guard`` refuses
``/replay/…`` without it before any route runs, and the routes check it again. The
viewer's own port is on loopback only (``server.replay_viewer``).
"""

from __future__ import annotations

from pathlib import Path
from urllib.parse import quote

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, StreamingResponse
from starlette.concurrency import run_in_threadpool

from haptwin.server import schemas as s
from haptwin.server.auth import Auth
from haptwin.server.replay_viewer import CSP, VIEWER, VIEWER_FILES, ReplayViewerError, chunks
from haptwin.server.routes.errors import GUARD, INVALID, refusals
from haptwin.study.service import NotFound

router = APIRouter(prefix="/replay", responses=refusals({401: GUARD[401]}))
#: What a replay route answers besides its redirect or file.
NO_RECORDING = refusals({**INVALID, 404: "no such trial, or it has no recording (yet)"})
#: A replay page's answer: a redirect to the viewer, opening the trial's recording.
TO_VIEWER = {303: {"description": "to the web viewer, opening the trial's replay.rrd"}}
#: A recording's answer: the ``.rrd`` file.
RRD_FILE = {200: {"description": "the recording", "content": {"application/octet-stream": {}}}}
#: The viewer's files: its page, its script and its WebAssembly.
VIEWER_FILE = {
    200: {
        "description": "a file of the viewer",
        "content": {t: {} for t in ("text/html", "text/javascript", "application/wasm")},
    }
}


def _console_recording(c, trial_id: int) -> Path:  # noqa: ANN001 - the Console
    """The ``.rrd`` of the trial numbered ``trial_id``: the recorder's (this run), else
    the study database's trial of that number; 404 when there is none (yet)."""
    finished = c.recorder.finished.get(trial_id) if c.recorder is not None else None
    path = (finished.files if finished is not None else {}).get("rrd")
    if path is None and c.study is not None:
        try:
            path = (c.study.service.trial(trial_id).get("files") or {}).get("rrd")
        except NotFound:
            path = None
    return _existing(path, f"trial {trial_id}")


def _study_recording(c, trial_id: int) -> Path:  # noqa: ANN001 - the Console
    """The ``.rrd`` of study trial ``trial_id``; 404 when there is none (yet)."""
    if c.study is None:
        raise HTTPException(404, detail="this console runs without a study database")
    try:
        trial = c.study.service.trial(trial_id)
    except NotFound as exc:
        raise HTTPException(404, detail=str(exc)) from None
    return _existing((trial.get("files") or {}).get("rrd"), f"study trial {trial_id}")


def _existing(path: str | None, what: str) -> Path:
    if not path or not Path(path).is_file():
        raise HTTPException(404, detail=f"{what} has no recording (yet): nothing to replay")
    return Path(path)


def _to_viewer(request: Request, recording: str) -> RedirectResponse:
    """To the viewer, opening ``recording`` (the absolute URL of a route below)."""
    url = str(request.url_for(recording, **request.path_params))
    return RedirectResponse(
        f"/replay/viewer/?url={quote(url, safe='')}&hide_welcome_screen&persist=0",
        status_code=303,
    )


def _rrd(path: Path, name: str) -> FileResponse:
    return FileResponse(
        path,
        media_type="application/octet-stream",
        filename=name,
        headers={"Cache-Control": "no-store"},
    )


def _replays(path: str, find, what: str, summary: str) -> None:
    """Two routes: ``path`` (a redirect to the viewer, which opens the recording) and
    ``path/replay.rrd`` (the recording ``find(console, trial_id)`` names)."""
    recording = f"{what.replace('-', '_')}_recording"

    @router.get(
        path,
        name=f"replay_{what.replace('-', '_')}",
        description=summary,
        status_code=303,
        response_class=RedirectResponse,
        responses={**TO_VIEWER, **NO_RECORDING},
    )
    def page(trial_id: s.RowId, request: Request, c: Auth) -> RedirectResponse:
        find(c, trial_id)
        return _to_viewer(request, recording)

    @router.get(
        f"{path}/replay.rrd",
        name=recording,
        response_class=FileResponse,
        responses={**RRD_FILE, **NO_RECORDING},
    )
    def rrd(trial_id: s.RowId, c: Auth) -> FileResponse:
        return _rrd(find(c, trial_id), f"{what.replace('_', '-')}{trial_id}.rrd")


_replays(
    "/trials/{trial_id}",
    _console_recording,
    "trial",
    "Replay the trial the console numbered ``trial_id`` in Rerun's web viewer.",
)
_replays(
    "/study-trials/{trial_id}",
    _study_recording,
    "study-trial",
    "Replay study trial ``trial_id`` in Rerun's web viewer.",
)


@router.get(
    "/viewer/{name:path}",
    response_model=None,
    responses={
        **VIEWER_FILE,
        **refusals(
            {**INVALID, 404: "the viewer has no such file", 503: "the viewer is not available"}
        ),
    },
)
async def viewer_file(name: str, c: Auth) -> HTMLResponse | StreamingResponse:
    """The web viewer's files, relayed from its loopback port (``name`` "" is its page)."""
    name = name or "index.html"
    if name not in VIEWER_FILES:
        raise HTTPException(404, detail=f"the viewer has no file {name!r}")
    try:
        if name == "index.html":
            page = await run_in_threadpool(VIEWER.page)
            return HTMLResponse(
                page,
                headers={
                    "Content-Security-Policy": CSP,
                    "Cache-Control": "no-store",
                    "Referrer-Policy": "no-referrer",
                },
            )
        upstream = await run_in_threadpool(VIEWER.open, name)
    except ReplayViewerError as exc:
        raise HTTPException(503, detail=str(exc)) from None
    headers = {"Cache-Control": "private, max-age=3600"}
    length = upstream.headers.get("rerun-final-length")
    if length:  # the viewer's page shows its loading progress from it
        headers["rerun-final-length"] = length
    return StreamingResponse(
        chunks(upstream),
        media_type=upstream.headers.get("Content-Type", "application/octet-stream"),
        headers=headers,
    )
