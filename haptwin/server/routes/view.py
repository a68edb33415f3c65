"""The 3D view: its key, viser's client page and the relay of its websocket to viser's
loopback port (``server.scene_view``), behind the token or the view key."""

from __future__ import annotations

import asyncio
import functools
from pathlib import Path

import viser
import websockets
from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import HTMLResponse

from haptwin.server import schemas as s
from haptwin.server.auth import Auth, presented
from haptwin.server.routes.errors import GUARD, HTML_PAGE, INVALID, refusals
from haptwin.server.scene_view import SECRET_HEADER, partner_origin, view_key
from haptwin.server.web_dir import WEB_DIR

VISER_CLIENT = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"

api_router = APIRouter(prefix="/api", responses=refusals(GUARD))
NO_VIEW = {404: "this console runs without a 3D view"}
router = APIRouter()


@functools.cache
def _viser_page() -> str:
    """viser's client page with the console's frame cap (web/view-throttle.js) and its
    bridge to the page (web/view-bridge.js: the key, the panel, the connection) run first."""
    scripts = "".join(
        f"<script>{(WEB_DIR / name).read_text()}</script>"
        for name in ("view-throttle.js", "view-bridge.js")
    )
    return VISER_CLIENT.read_text().replace("<head>", f"<head>\n{scripts}", 1)


@api_router.get("/view", responses=refusals(NO_VIEW))
def view_info(c: Auth) -> dict:
    if c.view is None:
        raise HTTPException(404, detail="this console runs without a 3D view")
    return {
        "port": c.view.port,
        "key": view_key(c.token),
        # posing: frames sent, frames skipped while no page was on screen
        "frames_posed": c.view.frames_posed,
        "frames_unwatched": c.view.frames_unwatched,
        "pages": c.pages.counts(),
        "clients": c.view.clients,
        "panel": c.view.panel_shown,
    }


@api_router.put("/view/panel", responses=refusals({**INVALID, 404: "no 3D view"}))
def view_panel(body: s.ViewPanelIn, c: Auth) -> dict:
    """Show viser's panel in the 3D view, or minimise it (for every page that shows it)."""
    if c.view is None:
        raise HTTPException(404, detail="this console runs without a 3D view")
    c.view.show_panel(body.show)
    return {"panel": c.view.panel_shown}


@router.get("/view/", response_model=None, responses={**HTML_PAGE, **refusals(NO_VIEW)})
def view_page(request: Request) -> object:
    """viser's own client page. It holds nothing of the run and changes nothing: what
    it shows comes over the websocket, which needs the token or the view key. Only
    the console's page (same origin, or the partner loopback name) may frame it."""
    console = request.app.state.console
    if console.view is None:
        raise HTTPException(404, detail="this console runs without a 3D view")
    framer = partner_origin(request.headers.get("host"), request.url.scheme)
    return HTMLResponse(
        _viser_page(),
        headers={
            "Content-Security-Policy": f"frame-ancestors 'self' {framer or ''}".strip(),
            "Referrer-Policy": "no-referrer",
            "Cache-Control": "no-store",
        },
    )


@router.websocket("/view")
@router.websocket("/view/")
async def view_socket(ws: WebSocket) -> None:
    """Relay between the browser and viser's loopback-only websocket server.

    ``server.guard`` has checked the token (or the view key) and the ``Origin``; viser
    accepts the relay's connection only because it presents the view's per-run secret.
    """
    console = ws.app.state.console
    admitted = console.check(presented(ws, query=True)[0]) or console.check_view(
        ws.query_params.get("key")
    )
    if not admitted or console.view is None:
        await ws.close(code=4401)
        return
    offered = ws.scope.get("subprotocols") or []
    await ws.accept(subprotocol=offered[0] if offered else None)
    upstream_url = f"ws://127.0.0.1:{console.view.port}"
    async with websockets.connect(
        upstream_url,
        subprotocols=offered,
        additional_headers={SECRET_HEADER: console.view.secret},
        max_size=None,
    ) as up:

        async def browser_to_viser() -> None:
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    return
                payload = message.get("bytes") or message.get("text")
                if payload is not None:
                    await up.send(payload)

        async def viser_to_browser() -> None:
            async for payload in up:
                if isinstance(payload, bytes):
                    await ws.send_bytes(payload)
                else:
                    await ws.send_text(payload)

        tasks = [
            asyncio.create_task(browser_to_viser()),
            asyncio.create_task(viser_to_browser()),
        ]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
