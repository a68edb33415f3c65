"""The pages: the console, the study page, report files, the favicon and the page's
assets; the pages want the token's cookie, set when the console is opened with it."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse

from haptwin.server.auth import COOKIE
from haptwin.server.auth import token_from as _token_of
from haptwin.server.routes.errors import GUARD, HTML_PAGE, INVALID, refusals
from haptwin.server.schemas import RowId
from haptwin.server.web_dir import WEB_DIR

router = APIRouter()


def _file_in(folder: Path, name: str) -> Path | None:
    """``folder / name`` if that is a file directly in ``folder`` (resolved); ``None`` for
    anything else: a name that leaves the folder, or one no file can have (a NUL byte,
    too long for the file system)."""
    try:
        path = (folder / name).resolve()
        return path if path.parent == folder and path.is_file() else None
    except (OSError, ValueError):
        return None


#: A page asked for without the token: a page that says so (not JSON).
NO_TOKEN_PAGE = {
    401: {"description": "missing or wrong access token", "content": {"text/html": {}}}
}


@router.get(
    "/",
    response_model=None,
    responses={
        **HTML_PAGE,
        303: {"description": "the token is now the cookie: the page"},
        **NO_TOKEN_PAGE,
        **refusals(INVALID),
    },
)
def page(request: Request, token: str | None = None) -> object:
    console = request.app.state.console
    if token is not None:
        if not console.check(token):
            return HTMLResponse("<h1>Wrong access token</h1>", status_code=401)
        response = RedirectResponse("/", status_code=303)  # the token leaves the URL
        response.set_cookie(COOKIE, token, httponly=True, samesite="strict")
        return response
    if not console.check(request.cookies.get(COOKIE)):
        return HTMLResponse(
            "<h1>haptwin</h1><p>Open the address <code>haptwin up</code> printed "
            "(it carries the access token).</p>",
            status_code=401,
        )
    return FileResponse(WEB_DIR / "index.html")


@router.get("/study", response_model=None, responses={**HTML_PAGE, **NO_TOKEN_PAGE})
def study_page(request: Request) -> object:
    """Studies, participants, trials and downloads, the TLX form, the report."""
    console = request.app.state.console
    if not console.check(request.cookies.get(COOKIE)):
        return HTMLResponse("<p>missing or wrong access token</p>", status_code=401)
    return FileResponse(WEB_DIR / "study.html")


@router.get(
    "/reports/{study_id}/{name}",
    response_model=None,
    response_class=FileResponse,
    responses={
        **refusals({**INVALID, 404: "no such report file: make the report first"}),
        # the console's door answers in JSON, the route (no study database) with a page
        401: {**refusals(GUARD)[401], "content": {"text/html": {}}},
    },
)
def report_file(study_id: RowId, name: str, request: Request) -> object:
    console = request.app.state.console
    if not console.check(_token_of(request)) or console.study is None:
        return HTMLResponse("<p>missing or wrong access token</p>", status_code=401)
    path = _file_in((console.study.report_dir / f"study{study_id}").resolve(), name)
    if path is None:
        raise HTTPException(404, detail=f"no report file {name!r}; make the report first")
    return FileResponse(path)


@router.get("/favicon.ico", include_in_schema=False)
def favicon() -> FileResponse:
    return FileResponse(WEB_DIR / "favicon.svg", media_type="image/svg+xml")


@router.get(
    "/web/{name}",
    response_model=None,
    response_class=FileResponse,
    responses=refusals({**INVALID, 404: "no such asset"}),
)
def asset(name: str) -> object:
    path = _file_in(WEB_DIR, name)
    if path is None:
        raise HTTPException(404, detail=f"no asset {name!r}")
    return FileResponse(path)
