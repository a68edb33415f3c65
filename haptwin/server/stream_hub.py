"""The telemetry stream's one sender: each frame built and encoded once, for every client.

A thread (``haptwin-stream``) builds the newest frame ``hz`` times a second while any
client is connected, encodes it to JSON text once and offers the text to every client.
Each client holds one frame, the newest (a slot of size one, ``StreamClient``): a client
whose socket is slow skips the frames it had no time for instead of queueing them, and
its slowness reaches neither the other clients nor the event loop. The frame (the
telemetry row's view, the trial, the obstacles) is built in that thread, never on the
event loop, which stays free for the requests: an e-stop, ``GET /api/state``.

The number of clients is capped (``max_clients``: ``[console] stream_clients`` in the
config file, default 16). ``join`` refuses one more, and ``routes.stream`` closes its
websocket with code 1013 (try again later) and the reason.
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
from collections.abc import Callable, Iterable

from haptwin.errors import ConfigError

#: Frames per second the stream sends to a page on screen.
STREAM_HZ = 30.0

log = logging.getLogger(__name__)


class StreamClient:
    """One client's slot: the newest frame it has not taken yet, on its event loop.

    ``offer`` and the takes run on ``loop`` (the hub calls into it thread-safely).
    """

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self._frame: str | None = None
        self._ready = asyncio.Event()
        #: Frames offered, and those replaced in the slot before the client took them.
        self.offered = 0
        self.skipped = 0

    def offer(self, frame: str) -> None:
        """Put ``frame`` in the slot, replacing a frame not taken yet."""
        if self._frame is not None:
            self.skipped += 1
        self._frame = frame
        self.offered += 1
        self._ready.set()

    def take(self) -> str | None:
        """The frame in the slot (emptying it), or ``None`` when there is none."""
        frame, self._frame = self._frame, None
        self._ready.clear()
        return frame

    async def next(self) -> str:
        """The newest frame, once the slot holds one."""
        while True:
            await self._ready.wait()
            frame = self.take()
            if frame is not None:
                return frame


def _offer_all(clients: Iterable[StreamClient], frame: str) -> None:
    for client in clients:
        client.offer(frame)


class StreamHub:
    """Builds the stream's frames in a thread of its own and offers each to all clients.

    Args:
        build: the frame, as a JSON-serialisable dict (called in the hub's thread).
        max_clients: clients served at once; one more is refused (``join``).
        hz: frames per second [Hz].
    """

    def __init__(
        self, build: Callable[[], dict], max_clients: int = 16, hz: float = STREAM_HZ
    ) -> None:
        if not isinstance(max_clients, int) or isinstance(max_clients, bool) or max_clients < 1:
            raise ConfigError("stream_clients", f"must be a whole number >= 1, got {max_clients!r}")
        if not hz > 0:
            raise ConfigError("hz", f"must be positive, got {hz!r}")
        self.build = build
        self.max_clients = max_clients
        self.period = 1.0 / hz
        self._lock = threading.Lock()
        self._clients: dict[asyncio.AbstractEventLoop, set[StreamClient]] = {}
        self._thread: threading.Thread | None = None
        self._closed = threading.Event()
        self._last_error = ""
        #: Frames built, and clients refused because the stream was full.
        self.frames = 0
        self.refused = 0

    @property
    def count(self) -> int:
        """Clients connected now."""
        with self._lock:
            return sum(len(c) for c in self._clients.values())

    def join(self) -> StreamClient | None:
        """A slot for a new client on the running event loop, or ``None`` when
        ``max_clients`` are connected (nothing changes)."""
        loop = asyncio.get_running_loop()
        with self._lock:
            if sum(len(c) for c in self._clients.values()) >= self.max_clients:
                self.refused += 1
                return None
            client = StreamClient(loop)
            self._clients.setdefault(loop, set()).add(client)
            if self._thread is None and not self._closed.is_set():
                self._thread = threading.Thread(
                    target=self._run, name="haptwin-stream", daemon=True
                )
                self._thread.start()
        return client

    def leave(self, client: StreamClient) -> None:
        """``client`` has gone; the thread ends with the last one."""
        with self._lock:
            group = self._clients.get(client.loop)
            if group is not None:
                group.discard(client)
                if not group:
                    del self._clients[client.loop]

    def publish(self, frame: str) -> None:
        """Offer ``frame`` to every client: one call into each client's event loop."""
        with self._lock:
            groups = [(loop, tuple(clients)) for loop, clients in self._clients.items()]
        for loop, clients in groups:
            try:
                loop.call_soon_threadsafe(_offer_all, clients, frame)
            except RuntimeError:  # that loop has closed: its clients are gone
                continue

    def frame(self) -> str | None:
        """The newest frame as JSON text, ``None`` if it could not be built (logged
        once per distinct reason)."""
        try:
            text = json.dumps(self.build())
        except Exception as exc:  # the ring closed, a command timed out: skip this frame
            reason = f"{type(exc).__name__}: {exc}"
            if reason != self._last_error:
                log.warning("stream frame not built: %s", reason)
                self._last_error = reason
            return None
        self._last_error = ""
        self.frames += 1
        return text

    def _run(self) -> None:
        next_at = time.monotonic()
        while not self._closed.is_set():
            with self._lock:
                if not self._clients:
                    self._thread = None  # a client joining now starts a new thread
                    return
            text = self.frame()
            if text is not None:
                self.publish(text)
            now = time.monotonic()
            next_at = max(next_at + self.period, now)  # late frames are not caught up
            self._closed.wait(next_at - now)

    def close(self) -> None:
        """Stop building frames (the console is closing)."""
        self._closed.set()
        with self._lock:
            thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(2.0)
