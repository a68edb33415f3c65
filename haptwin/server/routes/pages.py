"""The pages: the console, the study page, report files, the favicon and the page's
assets; the pages want the token's cookie, set when the console is opened with it."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse

from haptwin.server.auth import COOKIE
from haptwin.server.auth import token_from as _token_of
from haptwin.server.web_dir import WEB_DIR

router = APIRouter()


@router.get("/", response_model=None)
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


@router.get("/study", response_model=None)
def study_page(request: Request) -> object:
    """Studies, participants, trials and downloads, the TLX form, the report."""
    console = request.app.state.console
    if not console.check(request.cookies.get(COOKIE)):
        return HTMLResponse("<p>missing or wrong access token</p>", status_code=401)
    return FileResponse(WEB_DIR / "study.html")


@router.get("/reports/{study_id}/{name}", response_model=None)
def report_file(study_id: int, name: str, request: Request) -> object:
    console = request.app.state.console
    if not console.check(_token_of(request)) or console.study is None:
        return HTMLResponse("<p>missing or wrong access token</p>", status_code=401)
    folder = (console.study.report_dir / f"study{study_id}").resolve()
    path = (folder / name).resolve()
    if path.parent != folder or not path.is_file():
        raise HTTPException(404, detail=f"no report file {name!r}; make the report first")
    return FileResponse(path)


@router.get("/favicon.ico", include_in_schema=False)
def favicon() -> FileResponse:
    return FileResponse(WEB_DIR / "favicon.svg", media_type="image/svg+xml")


@router.get("/web/{name}", response_model=None)
def asset(name: str) -> object:
    path = (WEB_DIR / name).resolve()
    if path.parent != WEB_DIR or not path.is_file():
        raise HTTPException(404)
    return FileResponse(path)
