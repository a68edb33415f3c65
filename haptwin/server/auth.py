"""The console's access token check, shared by every route module."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any

from fastapi import Depends, HTTPException, Request

if TYPE_CHECKING:
    from haptwin.server.app import Console

COOKIE = "haptwin_token"


def token_from(request: Request) -> str | None:
    """The token a request presents: ``Authorization: Bearer``, else the cookie."""
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip()
    return request.cookies.get(COOKIE)


def authorised(request: Request) -> Any:
    """The console, if the request carries its token; 401 otherwise."""
    console: Console = request.app.state.console
    if not console.check(token_from(request)):
        raise HTTPException(401, detail="missing or wrong access token")
    return console


Auth = Annotated[Any, Depends(authorised)]
