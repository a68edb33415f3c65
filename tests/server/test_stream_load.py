"""The e-stop and ``GET /api/state`` under a full telemetry stream, the stream's cap, and
its frames built once for all clients with only the newest kept for a slow one."""

from __future__ import annotations

import asyncio
import queue
import threading
import time

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import field
from haptwin.errors import ConfigError
from haptwin.runtime.config_file import STREAM_CLIENTS
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app
from haptwin.server.page_visibility import PageVisibility
from haptwin.server.routes.stream import FULL, _send_frames
from haptwin.server.stream_hub import StreamHub
from tests.server.stream_load import first_message_from, latched, rows_past, stream_clients

TOKEN = "stream-load-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def supervisor():
    sup = ControlSupervisor(ProcessConfig(overrun="report"))
    sup.start(timeout=300)  # a loaded machine takes minutes to import the simulation
    yield sup
    sup.stop()


@pytest.fixture
def client(supervisor):
    with TestClient(create_app(supervisor, TOKEN)) as c:
        yield c
    supervisor.send(cmd.Reset())


def test_estop_under_stream_load_latches_from_the_tick_it_names(supervisor, client):
    """With the stream full (16 clients), ``POST /api/estop`` answers with the tick from
    which the rows show the latch; every row from it says latched, as do the stream's
    messages and ``GET /api/state``."""
    assert STREAM_CLIENTS == 16
    with stream_clients(client, TOKEN, STREAM_CLIENTS) as sockets:
        reader = supervisor.reader()
        assert not any(latched(reader.latest()))  # the press latches, not an older stop
        response = client.post("/api/estop", headers=AUTH)
        assert response.status_code == 200, response.text
        tick = response.json()["data"]["tick"]
        rows = rows_past(reader, tick + 10)
        ticks = field(rows, "tick").astype(int)
        assert reader.lost == 0
        assert all(latched(rows[ticks >= tick])) and not any(latched(rows[ticks < tick]))
        state = client.get("/api/state", headers=AUTH)
        assert state.status_code == 200
        assert state.json()["tick"] >= tick and "estop" in state.json()["faults"]["master"]
        for ws in sockets:
            message = first_message_from(ws, tick)
            assert "estop" in message["faults"]["master"] and "estop" in message["faults"]["slave"]
    assert supervisor.latched() == ["estop"]


def test_an_estop_is_not_held_back_by_a_command_waiting_for_its_reply(supervisor):
    """A command in flight holds the supervisor's command lock until its reply; the
    e-stop goes through the ring's e-stop word and latches meanwhile."""
    held, release = threading.Event(), threading.Event()

    def command_in_flight() -> None:
        with supervisor._lock:
            held.set()
            release.wait(30)

    holder = threading.Thread(target=command_in_flight)
    holder.start()
    try:
        assert held.wait(10)
        reply = supervisor.estop()
        assert reply.ok and reply.data["tick"] > 0
        assert supervisor.latched() == ["estop"]
        assert holder.is_alive()  # the lock was held throughout
    finally:
        release.set()
        holder.join(10)
    supervisor.send(cmd.Reset())


def test_the_17th_stream_client_is_refused_while_16_are_connected(client):
    hub = client.app.state.console.stream
    with stream_clients(client, TOKEN, 16) as sockets:
        assert hub.count == 16
        # refused before or at its first message (the close may come with the handshake)
        with pytest.raises(WebSocketDisconnect) as refused:
            with client.websocket_connect(f"/api/stream?token={TOKEN}") as extra:
                extra.receive_json()
        assert refused.value.code == FULL
        assert refused.value.reason.startswith("stream full: 16 of 16 clients connected")
        assert hub.count == 16 and hub.refused == 1
        for ws in sockets:  # the connected clients are served on
            assert "tick" in ws.receive_json()
        sockets[0].close()
        deadline = time.monotonic() + 10  # the server frees its place once it sees it
        while hub.count > 15:
            assert time.monotonic() < deadline, hub.count
            time.sleep(0.01)
        # one place free: the next client is served
        with client.websocket_connect(f"/api/stream?token={TOKEN}") as again:
            assert "tick" in again.receive_json()
        assert hub.refused == 1


def test_the_stream_cap_comes_from_create_app(supervisor):
    with TestClient(create_app(supervisor, TOKEN, stream_clients=1)) as c:
        with c.websocket_connect(f"/api/stream?token={TOKEN}") as first:
            first.receive_json()
            with c.websocket_connect(f"/api/stream?token={TOKEN}") as second:
                with pytest.raises(WebSocketDisconnect) as refused:
                    second.receive_json()
            assert refused.value.code == FULL and "1 of 1" in refused.value.reason


@pytest.mark.parametrize("bad", [0, -1, True, 2.5, "16"])
def test_a_bad_cap_is_refused(bad):
    with pytest.raises(ConfigError, match="stream_clients"):
        StreamHub(dict, max_clients=bad)


class _Socket:
    """A websocket the sender writes to; ``hold`` makes its next send wait for ``go``."""

    def __init__(self) -> None:
        self.sent: list[str] = []
        self.hold = False
        self.go = asyncio.Event()
        self.waiting = False

    async def send_text(self, text: str) -> None:
        if self.hold:
            self.waiting = True
            await self.go.wait()
            self.hold = self.waiting = False
        self.sent.append(text)


async def _until(predicate, what: str) -> None:
    for _ in range(4000):  # a bound, not a timing claim
        if predicate():
            return
        await asyncio.sleep(0.005)
    raise AssertionError(f"never: {what}")


def test_a_slow_client_receives_the_newest_frame_and_frames_are_encoded_once():
    """Each frame is built and encoded once and the same text goes to every client; a
    client stuck in a send finds only the newest frame when it is free again, the
    frames in between dropped, while a fast client got every one."""
    frames: queue.Queue = queue.Queue()

    async def scenario() -> None:
        hub = StreamHub(frames.get, max_clients=4)
        pages = PageVisibility()
        slow, fast = hub.join(), hub.join()
        slow_ws, fast_ws = _Socket(), _Socket()
        slow_ws.hold = True
        tasks = [
            asyncio.create_task(_send_frames(slow_ws, slow, pages, pages.join())),
            asyncio.create_task(_send_frames(fast_ws, fast, pages, pages.join())),
        ]
        try:
            frames.put({"n": 1})
            await _until(lambda: slow_ws.waiting and len(fast_ws.sent) == 1, "frame 1 out")
            for n in range(2, 6):
                frames.put({"n": n})
                await _until(lambda n=n: len(fast_ws.sent) == n, f"frame {n} to the fast one")
            slow_ws.go.set()
            await _until(lambda: len(slow_ws.sent) == 2, "the slow client's next frame")
            assert slow_ws.sent == ['{"n": 1}', '{"n": 5}']  # 2, 3 and 4 dropped
            assert fast_ws.sent == [f'{{"n": {n}}}' for n in range(1, 6)]
            assert (slow.skipped, fast.skipped) == (3, 0)
            assert hub.frames == 5  # one encoding per frame, for both clients
            assert slow_ws.sent[1] is fast_ws.sent[4]  # the very same text
        finally:
            for task in tasks:
                task.cancel()
            hub.leave(slow)
            hub.leave(fast)
            frames.put({"n": 0})  # the hub's thread takes this one and ends
            hub.close()

    asyncio.run(scenario())
