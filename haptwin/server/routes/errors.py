"""How refusals reach a client: invalid input and a refused configuration are 422s
with a message, a latched stop a 409 naming what latched, and a study database that
cannot be read or written (a full disk) a 503 with the reason, from whichever route."""

from __future__ import annotations

import errno

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from haptwin.control.latched import StopLatched
from haptwin.errors import ConfigError
from haptwin.study.db import StorageError


async def invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
    # Without the offending input: it may be NaN, which JSON cannot carry.
    errors = [
        {"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
        for e in exc.errors()
    ]
    return JSONResponse(status_code=422, content={"detail": errors})


async def config_error(_: Request, exc: ConfigError) -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": str(exc)})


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
    app.add_exception_handler(ConfigError, config_error)
    app.add_exception_handler(StopLatched, stop_latched)
    app.add_exception_handler(StorageError, storage_error)
    app.add_exception_handler(OSError, disk_full)
