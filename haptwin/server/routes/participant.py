"""The participant screen: the page, its camera's frames, and what the experimenter sees
of it (``server.participant_camera``).

``GET /participant?key=<key>`` is the page a participant watches when the slave's
workspace is out of their sight; the key (``participant_key``, from ``GET
/api/participant``) admits it and its frames only. ``GET /api/participant/frame.jpg``
gives the camera's next frame (a long poll of at most a second). ``GET /api/participant``
gives the experimenter the page's address, the frame rate, the latency and the delay.
"""

from __future__ import annotations

import html

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import FileResponse, HTMLResponse, Response

from haptwin.server.auth import Auth, token_from
from haptwin.server.participant_camera import participant_key
from haptwin.server.routes.errors import GUARD, HTML_PAGE, INVALID, refusals
from haptwin.server.web_dir import WEB_DIR

router = APIRouter()
#: A sequence number of no frame (``after``): any frame.
_LAST_SEQ = 2**62


def _seen_by(request: Request, key: str | None) -> bool:
    """Whether the request may see the camera: the participant's key or the token."""
    console = request.app.state.console
    given = token_from(request)
    return console.check(given) or console.check_participant(key or given)


@router.get(
    "/participant",
    response_model=None,
    responses={
        **HTML_PAGE,
        401: {"description": "missing or wrong key", "content": {"text/html": {}}},
        **refusals(INVALID),
    },
)
def participant_page(request: Request, key: str | None = None) -> object:
    """The participant's screen: the slave's workspace from a fixed camera (the lab's
    own camera's stream, if the lab file names one)."""
    if not _seen_by(request, key):
        return HTMLResponse(
            "<h1>haptwin</h1><p>Open the participant screen's address from the console "
            "(it carries the screen's key).</p>",
            status_code=401,
        )
    url = request.app.state.console.camera_url
    if url is not None:
        return HTMLResponse(_LAB_CAMERA_PAGE.format(url=html.escape(url, quote=True)))
    return FileResponse(WEB_DIR / "participant.html")


#: A lab camera's stream, full screen; its frame rate and latency are the camera's own.
_LAB_CAMERA_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>haptwin · participant screen</title>
<style>html, body {{ margin: 0; height: 100%; background: #111; }}
body {{ display: flex; align-items: center; justify-content: center; }}
img {{ max-width: 100vw; max-height: 100vh; height: 100vh; object-fit: contain; }}</style>
</head><body><img id="camera" src="{url}" alt="the slave's workspace, from the lab's camera">
</body></html>
"""


@router.get(
    "/api/participant/frame.jpg",
    response_class=Response,
    responses={
        **refusals({**GUARD, **INVALID, 503: "the camera cannot draw here (the reason)"}),
        200: {"content": {"image/jpeg": {}}, "description": "the frame; X-Frame-Seq its number"},
        204: {"description": "no new frame within a second: ask again"},
    },
)
def frame(
    request: Request, after: int = Query(0, ge=0, le=_LAST_SEQ), key: str | None = None
) -> Response:
    """The camera's next frame after number ``after`` (0: the newest), as JPEG."""
    if not _seen_by(request, key):
        raise HTTPException(401, detail="missing or wrong access token")
    camera = request.app.state.console.camera
    got = camera.next_frame(after)
    if got is None:
        if camera.error:
            raise HTTPException(503, detail=camera.error)
        return Response(status_code=204)
    jpeg, meta = got
    headers = {
        "X-Frame-Seq": str(meta["seq"]),
        "X-Frame-Latency-Ms": f"{meta['latency_ms']:.1f}",
        "Cache-Control": "no-store",
    }
    return Response(jpeg, media_type="image/jpeg", headers=headers)


@router.get("/api/participant", responses=refusals(GUARD))
def participant_status(c: Auth) -> dict:
    """The participant screen's address (with its key) and how its camera does: frame
    rate [Hz], latency from the slave's pose to the frame and the delay it carries [ms]."""
    status = c.camera.status()
    if c.camera_url is not None:  # the lab's camera: its rate and latency are its own
        status.update(error="", source="lab camera", camera_url=c.camera_url)
    else:
        status["source"] = "rendered"
    return {"url": f"/participant?key={participant_key(c.token)}", **status}
