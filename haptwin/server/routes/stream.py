"""The telemetry stream: the latest row as the page reads it, 30 times a second, behind
the token."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from haptwin.server.auth import presented
from haptwin.server.state_view import row_state

#: Messages per second on ``/api/stream``.
STREAM_HZ = 30.0

router = APIRouter()


@router.websocket("/api/stream")
async def stream(ws: WebSocket) -> None:
    console = ws.app.state.console
    if not console.check(presented(ws, query=True)[0]):
        await ws.close(code=4401)
        return
    await ws.accept()
    try:
        while True:
            row = console.reader.latest()
            message = row_state(row) if row is not None else {}
            message["control_alive"] = console.supervisor.alive
            message["trial"] = console.trial_info(message.get("trial_id", 0))
            message["obstacles"] = [o.model_dump() for o in console.obstacles.values()]
            await ws.send_json(message)
            await asyncio.sleep(1.0 / STREAM_HZ)
    except (WebSocketDisconnect, RuntimeError):
        return
