"""The telemetry stream: the latest row as the page reads it, 30 times a second, behind
the token. The page says on it whether its tab is on screen (``{"visible": bool}``,
``server.page_visibility``): a hidden page gets one message a second, and the 3D view
is not posed while no page is on screen. Any other message closes the stream (1003)."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from haptwin.server.auth import presented
from haptwin.server.page_visibility import PageVisibility
from haptwin.server.state_view import row_state

#: Messages per second on ``/api/stream``, and to a page whose tab is hidden.
STREAM_HZ = 30.0
HIDDEN_HZ = 1.0
#: Close code for a message that is not ``{"visible": true|false}``.
UNSUPPORTED = 1003

router = APIRouter()


@router.websocket("/api/stream")
async def stream(ws: WebSocket) -> None:
    console = ws.app.state.console
    if not console.check(presented(ws, query=True)[0]):
        await ws.close(code=4401)
        return
    await ws.accept()
    pages = console.pages
    page = pages.join()
    listening = asyncio.create_task(_visibility(ws, pages, page))
    try:
        while not listening.done():
            row = console.reader.latest()
            message = row_state(row) if row is not None else {}
            message["control_alive"] = console.supervisor.alive
            message["trial"] = console.trial_info(message.get("trial_id", 0))
            message["obstacles"] = [o.model_dump() for o in console.obstacles.values()]
            await ws.send_json(message)
            hz = STREAM_HZ if pages.visible(page) else HIDDEN_HZ
            await asyncio.wait({listening}, timeout=1.0 / hz)
    except (WebSocketDisconnect, RuntimeError):
        return
    finally:
        listening.cancel()
        pages.leave(page)


async def _visibility(ws: WebSocket, pages: PageVisibility, page: int) -> None:
    """Take the page's ``{"visible": bool}`` messages until it goes; close on others."""
    try:
        while True:
            try:
                said = await ws.receive_json()
            except ValueError:  # not JSON
                said = None
            if not isinstance(said, dict) or not isinstance(said.get("visible"), bool):
                await ws.close(code=UNSUPPORTED, reason='the stream takes {"visible": bool}')
                return
            pages.set(page, said["visible"])
    except (WebSocketDisconnect, RuntimeError):
        return
