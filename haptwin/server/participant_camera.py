"""The participant screen's frames, as the console serves them (``routes.participant``).

A participant who cannot see the slave's workspace directly (the paper's next
experiment) watches it on a screen: ``/participant`` shows the frames of a fixed camera
at the slave's table. In simulation the camera is MuJoCo's offscreen renderer in a
process of its own (``server.camera_render``), started on the first request for a
frame, drawing only while a page asks for frames and carrying the link's delay.

``ParticipantCamera`` starts that process, takes its frames on a thread, and gives each
request the next frame (``next_frame``: a long poll, so that no request outlives a
second and the console's shutdown never waits for one). ``status`` gives the
experimenter the frame rate, the latency from the slave's pose to the frame and the
delay it carries. The participant's key (``participant_key``) admits the page and its
frames only: it can see, not command (``server.guard``).
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import multiprocessing as mp
import os
import threading
import time
from collections import deque
from collections.abc import Callable

from haptwin.server.camera_render import CameraSpec, LinkDraw, render_main
from haptwin.sim.world import SimConfig
from haptwin.task.layout import TaskLayout

#: The camera draws while a page asked for a frame this recently [s].
WATCHED_S = 2.0
#: How long a request waits for the next frame [s].
FRAME_WAIT_S = 1.0
#: The offscreen OpenGL backends tried, in order (``MUJOCO_GL``).
BACKENDS = ("egl", "osmesa")


def participant_key(token: str) -> str:
    """The key of the participant screen's scope, derived from the access token
    (HMAC-SHA256): it admits ``/participant`` and its frames, nothing else."""
    return hmac.new(token.encode(), b"haptwin participant screen", hashlib.sha256).hexdigest()[:32]


def participant_key_matches(given: str | None, token: str) -> bool:
    """Whether ``given`` is the participant key of ``token``, in constant time."""
    if not given:
        return False
    expected = participant_key(token).encode()
    return hmac.compare_digest(given.encode("utf-8", "surrogatepass"), expected)


class ParticipantCamera:
    """The camera process and its latest frame.

    Args:
        ring_name: the name of the telemetry ring the slave's pose is read from, asked
            when the camera starts.
        sim: the simulated world (its layout, the slave's scene).
        delayed_rows: the ring holds the slave's records as they reached the master
            (a lab's): no further delay is added.
        link: the link's delay, jitter and loss now (``None``: as ``delayed_rows``
            says, none added), asked each second.
        layout: the task's layout now (the console's obstacles), asked when the camera
            starts; ``set_layout`` gives each change after that.
        unavailable: why no camera can be rendered here (a real slave's workspace), ""
            if one can.
        spec: the camera.
    """

    def __init__(
        self,
        ring_name: Callable[[], str],
        sim: SimConfig,
        delayed_rows: bool,
        link: Callable[[], LinkDraw | None] = lambda: None,
        layout: Callable[[], TaskLayout] | None = None,
        unavailable: str = "",
        spec: CameraSpec | None = None,
    ) -> None:
        self.ring_name, self.sim, self.delayed_rows = ring_name, sim, delayed_rows
        self.link, self.spec = link, spec or CameraSpec()
        self._lock = threading.Condition()
        self._proc: mp.process.BaseProcess | None = None
        self._conn = None
        self._thread: threading.Thread | None = None
        self._frame: tuple[bytes, dict] | None = None
        self._wanted_at = 0.0
        self._active = False
        self._closed = False
        self._times: deque[float] = deque(maxlen=64)
        self._layout_now = layout
        self._sent_link: LinkDraw | None = None
        self._link_at = 0.0
        #: What went wrong with the renderer, "" while it works (or has not started).
        self.error = unavailable
        #: The OpenGL backend the renderer runs on ("" before it started).
        self.backend = ""

    # -- the process -----------------------------------------------------------------

    def _start(self) -> None:
        """Spawn the camera's process on the first backend that starts (called locked)."""
        ctx = mp.get_context("spawn")
        chosen = os.environ.get("MUJOCO_GL")
        errors = []
        for backend in (chosen,) if chosen else BACKENDS:
            ours, theirs = ctx.Pipe(duplex=True)
            before = os.environ.get("MUJOCO_GL")
            os.environ["MUJOCO_GL"] = backend  # read by MuJoCo as the child imports it
            try:
                proc = ctx.Process(
                    target=render_main,
                    args=(theirs, self.ring_name(), self.sim, self.spec, self.delayed_rows),
                    name="haptwin-participant-camera",
                    daemon=True,
                )
                proc.start()
            finally:
                if before is None:
                    os.environ.pop("MUJOCO_GL", None)
                else:
                    os.environ["MUJOCO_GL"] = before
            theirs.close()
            reply = ours.recv() if ours.poll(60.0) else ("error", "the renderer did not start")
            if reply[0] == "ready":
                self._proc, self._conn, self.backend = proc, ours, backend
                if self._layout_now is not None:
                    ours.send(("layout", self._layout_now()))
                self._thread = threading.Thread(target=self._receive, daemon=True)
                self._thread.start()
                self.error = ""
                return
            errors.append(str(reply[1]))
            proc.join(5.0)
            ours.close()
        self.error = "; ".join(errors) + (
            ": install EGL (Debian: libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6)"
        )

    def _receive(self) -> None:
        conn = self._conn
        while True:
            try:
                kind, *rest = conn.recv()
            except (EOFError, OSError):
                with self._lock:
                    if not self._closed:
                        self.error = "the participant camera's process ended"
                    self._lock.notify_all()
                return
            if kind == "frame":
                with self._lock:
                    self._frame = (rest[0], rest[1])
                    now = time.monotonic()
                    self._times.append(now)
                    if now - self._wanted_at > WATCHED_S:  # nobody asks: stop drawing
                        self._keep_active(False)
                    self._lock.notify_all()

    def _tell(self, message: tuple) -> None:
        if self._conn is not None:
            with contextlib.suppress(OSError, BrokenPipeError):
                self._conn.send(message)

    # -- what the routes ask -----------------------------------------------------------

    def next_frame(self, after: int, timeout: float = FRAME_WAIT_S) -> tuple[bytes, dict] | None:
        """The newest frame after sequence number ``after`` (0: any), waiting for it up
        to ``timeout`` [s]; ``None`` if none came (``error`` says why, if anything is
        wrong). Asking keeps the camera drawing for ``WATCHED_S``."""
        with self._lock:
            if self._closed:
                return None
            if self._proc is None and not self.error:
                self._start()
            if self._proc is None:
                return None
            self._wanted_at = time.monotonic()
            self._keep_active(True)
            self._send_link()
            deadline = time.monotonic() + timeout
            while self._frame is None or self._frame[1]["seq"] <= after:
                left = deadline - time.monotonic()
                if left <= 0 or self._closed or self.error:
                    return None
                self._lock.wait(left)
            return self._frame

    def _keep_active(self, on: bool) -> None:
        if on != self._active:
            self._active = on
            self._tell(("active", on))

    def _send_link(self) -> None:
        now = time.monotonic()
        if self.delayed_rows or now - self._link_at < 1.0:
            return
        self._link_at = now
        link = self.link() or LinkDraw()
        if link != self._sent_link:
            self._sent_link = link
            self._tell(("link", link))

    @property
    def running(self) -> bool:
        """Whether the camera's process has started (on a first frame's request)."""
        return self._proc is not None

    def set_layout(self, layout: TaskLayout) -> None:
        """Show ``layout``'s obstacles from the next frame on."""
        with self._lock:
            self._tell(("layout", layout))

    def status(self) -> dict:
        """Frame rate over the last frames [Hz], the last frame's latency from the
        slave's pose to the frame and the delay it carries [ms], whether a page
        watches, the backend and any error."""
        with self._lock:
            now = time.monotonic()
            watched = now - self._wanted_at < WATCHED_S
            if not watched:
                self._keep_active(False)
            recent = [t for t in self._times if now - t < 2.0]
            fps = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 2 else 0.0
            meta = self._frame[1] if self._frame is not None else None
            return {
                "watched": watched,
                "fps": round(fps, 1) if watched else 0.0,
                "latency_ms": round(meta["latency_ms"], 1) if meta else None,
                "delay_ms": round(meta["delay_ms"], 1) if meta else None,
                "render_ms": round(meta["render_ms"], 1) if meta else None,
                "backend": self.backend,
                "error": self.error,
                "size": [self.spec.width, self.spec.height],
            }

    def close(self) -> None:
        """End the camera's process."""
        with self._lock:
            self._closed = True
            self._tell(("stop", None))
            self._lock.notify_all()
            proc = self._proc
        if proc is not None:
            proc.join(5.0)
            if proc.is_alive():
                proc.kill()
