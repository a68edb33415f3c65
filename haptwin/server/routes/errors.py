"""How refusals reach a client, in one shape for every 4xx (``Refusal``): ``detail`` is
the reason in words; an invalid request (422) adds ``errors``, one per field, and a
latched stop (409) adds ``latched``, the names of what latched. A study database that
cannot be read or written (a full disk) is a 503 with the reason, from whichever route.
Each route lists the refusals it can give in OpenAPI (``refusals``)."""

from __future__ import annotations

import errno

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from haptwin.control.arm.latched import StopLatched
from haptwin.control.ipc.ring import RingClosed
from haptwin.errors import ConfigError, StateConflict
from haptwin.study.db import StorageError


class FieldError(BaseModel):
    """One invalid value of a request: where it is, why, and pydantic's error type."""

    loc: list[str | int] = Field(description='where: ["body", "x"], ["path", "study_id"]')
    msg: str
    type: str = Field(description="pydantic's error type, e.g. float_type, less_than_equal")


class Refusal(BaseModel):
    """Every 4xx and 503 of the API: nothing changed."""

    detail: str = Field(description="the reason, in words")
    errors: list[FieldError] | None = Field(None, description="422 of an invalid request")
    latched: list[str] | None = Field(None, description="409 of a latched stop: what latched")


def refusals(why: dict[int, str]) -> dict[int | str, dict]:
    """``responses=`` for a route: each status code in ``why`` with its meaning there,
    in the ``Refusal`` shape."""
    return {code: {"model": Refusal, "description": text} for code, text in why.items()}


#: What the console's door (``server.guard``) refuses on every ``/api`` route.
GUARD = {
    400: "malformed Content-Length, or a body that cannot be read as JSON",
    401: "missing or wrong access token",
    403: "a write (POST, PUT, DELETE) from another origin, or the page's without X-Haptwin-Client",
    413: "a request body over 1 MiB",
}
#: Invalid input: a value of the wrong type, out of its range, or an unknown field.
INVALID = {422: "invalid input (see errors); nothing changed"}
#: What a command to the control process can meet (``Console.send``).
SENDS = {
    409: "a stop is latched (see latched), or the state refuses the command now (a trial "
    "armed or none running, a name taken, the autopilot driving): nothing changed",
    422: "invalid input, or the control process refused the command; nothing changed",
    503: "the control process is down",
}
#: A page's answer: HTML, not JSON.
HTML_PAGE = {200: {"description": "the page", "content": {"text/html": {}}}}
#: A change of the study's design while a study trial is armed or running.
DESIGN = {
    409: "a stop is latched (see latched), or a study trial is armed or running and its "
    "design holds; nothing changed"
}


def _where(loc: list) -> str:
    return ".".join(str(p) for p in loc if p != "body") or "the request"


async def invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
    # Without the offending input: it may be NaN, which JSON cannot carry.
    errors = [
        {"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
        for e in exc.errors()
    ]
    detail = "; ".join(f"{_where(e['loc'])}: {e['msg']}" for e in errors) or "invalid request"
    return JSONResponse(status_code=422, content={"detail": detail, "errors": errors})


def _methods_at(request: Request) -> str:
    """Every method some route serves at the request's path (``Allow`` of a 405: the
    router names only the methods of the first route that matched the path)."""
    served = [
        method
        for method in ("DELETE", "GET", "HEAD", "PATCH", "POST", "PUT")
        if any(
            route.matches({**request.scope, "method": method})[0] == Match.FULL
            for route in request.app.router.routes
        )
    ]
    return ", ".join(served)


async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
    headers = dict(exc.headers or {})
    if exc.status_code == 405:
        headers["Allow"] = _methods_at(request)
    return JSONResponse(status_code=exc.status_code, content={"detail": detail}, headers=headers)


async def config_error(_: Request, exc: ConfigError) -> JSONResponse:
    status = 409 if isinstance(exc, StateConflict) else 422
    return JSONResponse(status_code=status, content={"detail": str(exc)})


async def state_conflict(_: Request, exc: StateConflict) -> JSONResponse:
    return JSONResponse(status_code=409, content={"detail": str(exc)})


async def ring_closed(_: Request, exc: RingClosed) -> JSONResponse:
    return JSONResponse(status_code=503, content={"detail": f"{exc}; restart it"})


async def stop_latched(_: Request, exc: StopLatched) -> JSONResponse:
    return JSONResponse(status_code=409, content={"detail": str(exc), "latched": exc.latched})


async def storage_error(_: Request, exc: StorageError) -> JSONResponse:
    return JSONResponse(status_code=503, content={"detail": str(exc)})


#: ``OSError`` numbers that mean the disk cannot take the write now (full, over quota).
DISK_FULL = frozenset({errno.ENOSPC, errno.EDQUOT})


async def disk_full(_: Request, exc: OSError) -> JSONResponse:
    """A file the console writes (obstacles, a report) met a full disk: 503 with why;
    any other ``OSError`` stays a server error."""
    if exc.errno not in DISK_FULL:
        raise exc
    return JSONResponse(
        status_code=503, content={"detail": f"the disk is full, make room and try again: {exc}"}
    )


def install_error_handlers(app: FastAPI) -> None:
    """Register the console's answers to invalid input, bad values, latched stops and a
    study database that cannot be written."""
    app.add_exception_handler(RequestValidationError, invalid_request)
    app.add_exception_handler(StarletteHTTPException, http_error)
    app.add_exception_handler(ConfigError, config_error)
    app.add_exception_handler(StateConflict, state_conflict)
    app.add_exception_handler(StopLatched, stop_latched)
    app.add_exception_handler(RingClosed, ring_closed)  # telemetry of a stopped process
    app.add_exception_handler(StorageError, storage_error)
    app.add_exception_handler(OSError, disk_full)
