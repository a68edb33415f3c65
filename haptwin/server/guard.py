"""The console's door: token, origin and body size, checked before any route runs.

A pure ASGI middleware, so its answers come before FastAPI reads or parses a body:

- ``/api/…``, ``/reports/…`` and ``/replay/…`` without the token (or with a malformed
  one) are a 401, and the body is never read;
- a state-changing request (POST, PUT, PATCH, DELETE) whose ``Origin`` is not the
  console's own (the ``Host`` it was sent to) is a 403; one authenticated by the cookie
  must also carry ``X-Haptwin-Client: console`` (403 otherwise). Bearer-token clients
  (the CLI, scripts) need neither: a browser cannot send another site's bearer token;
- a body over ``MAX_BODY`` bytes is a 413: by its ``Content-Length`` without reading it,
  or, chunked, as soon as what was read passes the limit;
- a websocket (``/api/stream``, ``/view``) from another origin is refused, and so is one
  that presents the cookie without any ``Origin`` (browsers always send one); the token
  is checked as for ``/api``, except that ``/view`` also admits the view key
  (``?key=``, ``view_check``);
- the participant screen's key (``participant_check``) admits the camera's frames
  (``PARTICIPANT_PATHS``, GET) and nothing else: any other ``/api`` route is a 403 to it;
- every response forbids framing by another origin (``frame-ancestors 'self'``), so a
  page on another port cannot overlay the console's buttons (clickjacking); a route
  that sets its own ``Content-Security-Policy`` (the 3D view's page, framed from the
  partner loopback name) keeps its own.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any
from urllib.parse import urlsplit

from starlette.requests import HTTPConnection
from starlette.responses import JSONResponse

from haptwin.server.auth import CLIENT_HEADER, CLIENT_VALUE, presented

#: Largest request body [bytes] the console accepts (1 MiB): every API body is a few
#: hundred bytes.
MAX_BODY = 1 << 20
WRITES = frozenset({"POST", "PUT", "PATCH", "DELETE"})
_PROTECTED = ("/api/", "/reports/", "/replay/")
_VIEW_SOCKETS = frozenset({"/view", "/view/"})
#: What the participant screen's key admits (``?key=`` or a bearer): its frames, read only.
PARTICIPANT_PATHS = frozenset({"/api/participant/frame.jpg"})
_NO_FOREIGN_FRAMES = [
    (b"content-security-policy", b"frame-ancestors 'self'"),
    (b"x-frame-options", b"SAMEORIGIN"),
]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def same_origin(origin: str, host: str | None) -> bool:
    """Whether the ``Origin`` header names the console's own address ``host`` (the
    request's ``Host`` header, ``name[:port]``)."""
    if not host:
        return False
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host.strip().lower()


def protected(path: str) -> bool:
    """Whether ``path`` needs the token before anything else happens."""
    return path == "/api" or path.startswith(_PROTECTED)


class ConsoleGuard:
    """ASGI middleware around the console app; ``check(token)`` says if a token is right."""

    def __init__(
        self,
        app: ASGIApp,
        check: Callable[[str | None], bool],
        view_check: Callable[[str | None], bool] | None = None,
        participant_check: Callable[[str | None], bool] | None = None,
    ) -> None:
        self.app = app
        self.check = check
        self.view_check = view_check
        self.participant_check = participant_check

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            await self._http(scope, receive, send)
        elif scope["type"] == "websocket":
            await self._websocket(scope, receive, send)
        else:
            await self.app(scope, receive, send)

    async def _http(self, scope: Scope, receive: Receive, original_send: Send) -> None:
        async def send(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                if not any(k.lower() == b"content-security-policy" for k, _ in headers):
                    message = {**message, "headers": [*headers, *_NO_FOREIGN_FRAMES]}
            await original_send(message)

        conn = HTTPConnection(scope)
        write = scope["method"] in WRITES
        origin = conn.headers.get("origin")
        if write and origin is not None and not same_origin(origin, conn.headers.get("host")):
            return await _refuse(scope, receive, send, 403, f"cross-origin request from {origin}")
        if protected(scope["path"]):
            token, kind = presented(conn)
            if not self.check(token):
                key = token or conn.query_params.get("key")
                if self.participant_check is None or not self.participant_check(key):
                    return await _refuse(scope, receive, send, 401, "missing or wrong access token")
                if write or scope["path"] not in PARTICIPANT_PATHS:
                    return await _refuse(
                        scope, receive, send, 403,
                        "the participant screen's key can see the slave's camera, not command",
                    )  # fmt: skip
            if write and kind == "cookie" and conn.headers.get(CLIENT_HEADER) != CLIENT_VALUE:
                return await _refuse(
                    scope, receive, send, 403, "the page's requests carry X-Haptwin-Client"
                )
        length = conn.headers.get("content-length")
        if length is not None:
            if not length.strip().isdigit():
                return await _refuse(scope, receive, send, 400, "malformed Content-Length")
            if int(length) > MAX_BODY:
                return await _too_large(scope, receive, send)
        if not write and length is None and "transfer-encoding" not in conn.headers:
            return await self.app(scope, receive, send)
        body = bytearray()
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None  # the client left before sending its body
            body += message.get("body", b"")
            if len(body) > MAX_BODY:
                return await _too_large(scope, receive, send)
            if not message.get("more_body", False):
                break
        await self.app(scope, _replay(bytes(body), receive), send)
        return None

    async def _websocket(self, scope: Scope, receive: Receive, send: Send) -> None:
        conn = HTTPConnection(scope)
        origin = conn.headers.get("origin")
        token, kind = presented(conn, query=True)
        if origin is not None and not same_origin(origin, conn.headers.get("host")):
            return await _close(receive, send, 4403)
        if origin is None and kind == "cookie":
            return await _close(receive, send, 4403)
        if not self.check(token) and not self._view_key(conn, scope["path"]):
            return await _close(receive, send, 4401)
        await self.app(scope, receive, send)
        return None

    def _view_key(self, conn: HTTPConnection, path: str) -> bool:
        """Whether a websocket to the 3D view presents its key (``?key=``)."""
        if self.view_check is None or path not in _VIEW_SOCKETS:
            return False
        return self.view_check(conn.query_params.get("key"))


def _replay(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that gives ``body`` once, then whatever the client sends next."""
    sent = False

    async def again() -> Message:
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    return again


async def _refuse(scope: Scope, receive: Receive, send: Send, status: int, detail: str) -> None:
    await JSONResponse({"detail": detail}, status_code=status)(scope, receive, send)


async def _too_large(scope: Scope, receive: Receive, send: Send) -> None:
    await _refuse(scope, receive, send, 413, f"request body over {MAX_BODY} bytes; refused")


async def _close(receive: Receive, send: Send, code: int) -> None:
    message = await receive()
    if message["type"] == "websocket.connect":
        await send({"type": "websocket.close", "code": code})
