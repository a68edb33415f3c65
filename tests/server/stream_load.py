"""Many telemetry stream clients at once, for the tests of the e-stop and the stream."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import numpy as np

from haptwin.control.ipc.layout import FAULT_BITS, field, unbits


@contextlib.contextmanager
def stream_clients(client, token: str, n: int) -> Iterator[list]:
    """``n`` websockets on ``/api/stream`` of the TestClient ``client``, each past its
    first message (all connected and served); closed at the end."""
    with contextlib.ExitStack() as stack:
        sockets = [
            stack.enter_context(client.websocket_connect(f"/api/stream?token={token}"))
            for _ in range(n)
        ]
        for ws in sockets:
            ws.receive_json()
        yield sockets


def latched(rows: np.ndarray) -> list[bool]:
    """For each telemetry row: whether the e-stop is latched on both arms."""
    return [
        "estop" in unbits(field(r, "faults_m"), FAULT_BITS)
        and "estop" in unbits(field(r, "faults_s"), FAULT_BITS)
        for r in np.atleast_2d(rows)
    ]


def first_message_from(ws, tick: int, most: int = 300) -> dict:
    """The first stream message of ``ws`` whose row is tick ``tick`` or later (at most
    ``most`` messages read: 10 s of stream)."""
    for _ in range(most):
        message = ws.receive_json()
        if message.get("tick", -1) >= tick:
            return message
    raise AssertionError(f"no stream message from tick {tick} in {most} messages")


def rows_past(reader, tick: int, most: int = 2000) -> np.ndarray:
    """The rows ``reader`` polls until one of tick ``tick`` or later is among them (at
    most ``most`` polls, 10 ms apart)."""
    rows = [reader.poll()]
    for _ in range(most):
        if len(rows[-1]) and field(rows[-1], "tick")[-1] >= tick:
            break
        time.sleep(0.01)
        rows.append(reader.poll())
    out = np.concatenate(rows)
    assert len(out) and field(out, "tick")[-1] >= tick, f"no row of tick {tick} came"
    return out
