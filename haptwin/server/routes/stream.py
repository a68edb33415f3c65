"""The telemetry stream: the latest row as the page reads it, 30 times a second, behind
the token. Each frame is built and encoded once for all clients (``server.stream_hub``),
and a client whose socket is slow gets the newest frame, the ones in between dropped.
At most ``[console] stream_clients`` clients (default 16) are served at once: one more
is closed with ``FULL`` and the reason. The page says on the stream whether its tab is on
screen (``{"visible": bool}``, ``server.page_visibility``): a hidden page gets one
message a second, and the 3D view is not posed while no page is on screen. Any other
message closes the stream (1003)."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from haptwin.server.auth import presented
from haptwin.server.page_visibility import PageVisibility
from haptwin.server.stream_hub import STREAM_HZ, StreamClient

#: Messages per second to a page whose tab is hidden (``STREAM_HZ`` to one on screen).
HIDDEN_HZ = 1.0
#: Close code for a message that is not ``{"visible": true|false}``.
UNSUPPORTED = 1003
#: Close code for a client over the cap (RFC 6455's "try again later").
FULL = 1013

__all__ = ["FULL", "HIDDEN_HZ", "STREAM_HZ", "UNSUPPORTED", "router"]

router = APIRouter()


@router.websocket("/api/stream")
async def stream(ws: WebSocket) -> None:
    console = ws.app.state.console
    if not console.check(presented(ws, query=True)[0]):
        await ws.close(code=4401)
        return
    hub = console.stream
    client = hub.join()
    await ws.accept()
    if client is None:
        n = hub.max_clients
        # A close reason holds at most 123 bytes.
        reason = f"stream full: {n} of {n} clients connected (raise [console] stream_clients)"
        await ws.close(code=FULL, reason=reason)
        return
    pages = console.pages
    page = pages.join()
    listening = asyncio.create_task(_visibility(ws, pages, page))
    sending = asyncio.create_task(_send_frames(ws, client, pages, page))
    try:
        await asyncio.wait({listening, sending}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        listening.cancel()
        sending.cancel()
        hub.leave(client)
        pages.leave(page)


async def _send_frames(ws: WebSocket, client: StreamClient, pages: PageVisibility, page: int):
    """Send the newest frame whenever there is one; to a hidden page once a second."""
    loop = asyncio.get_running_loop()
    last = -1.0 / HIDDEN_HZ
    try:
        while True:
            frame = await client.next()
            if not pages.visible(page):
                wait = last + 1.0 / HIDDEN_HZ - loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)
                    frame = client.take() or frame  # the newest by now
            await ws.send_text(frame)
            last = loop.time()
    except (WebSocketDisconnect, RuntimeError, OSError):  # the client has gone
        return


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
