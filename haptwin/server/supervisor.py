"""Start, watch and stop the control process from the console side."""

from __future__ import annotations

import itertools
import multiprocessing as mp
import threading
import time

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.ring import ProcessState, TelemetryReader, TelemetryRing
from haptwin.control.process import ProcessConfig, control_main
from haptwin.errors import HaptwinError

#: How often [s] the console tells the loop it is alive.
HEARTBEAT_S = 0.2


class ControlProcessDown(HaptwinError):
    """The control process is not running; commands are refused."""


class CommandRejected(HaptwinError):
    """The control process refused a command; nothing changed."""


class ControlSupervisor:
    """Owns the telemetry ring and the command pipes of one control process."""

    def __init__(self, config: ProcessConfig | None = None) -> None:
        self.config = config or ProcessConfig()
        self.ring: TelemetryRing | None = None
        self.process: mp.process.BaseProcess | None = None
        self.info: dict = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._beating = threading.Event()
        self._beat_thread: threading.Thread | None = None

    # -- lifecycle -------------------------------------------------------------------

    def start(self, timeout: float = 60.0) -> None:
        """Spawn the control process and wait until its loop runs."""
        ctx = mp.get_context("spawn")
        self.ring = TelemetryRing.create()
        self.ring.beat()
        cmd_recv, self._commands = ctx.Pipe(duplex=False)
        self._replies, reply_send = ctx.Pipe(duplex=False)
        self.process = ctx.Process(
            target=control_main,
            args=(self.config, self.ring.name, cmd_recv, reply_send),
            name="haptwin-control",
            daemon=True,
        )
        self.process.start()
        cmd_recv.close()
        reply_send.close()
        self._beating.set()
        self._beat_thread = threading.Thread(
            target=self._beat, name="haptwin-heartbeat", daemon=True
        )
        self._beat_thread.start()
        deadline = time.monotonic() + timeout
        while not self._replies.poll(0.05):
            if not self.process.is_alive():
                raise ControlProcessDown(
                    f"the control process exited during start-up (code {self.process.exitcode})"
                )
            if time.monotonic() > deadline:
                self.stop()
                raise ControlProcessDown("the control process did not start in time")
        try:
            self.info = self._replies.recv().data
        except EOFError:
            self.process.join(5.0)
            self.stop()
            raise ControlProcessDown(
                f"the control process exited during start-up (code {self.exitcode})"
            ) from None

    def _beat(self) -> None:
        while self._beating.is_set() and self.ring is not None:
            self.ring.beat()
            time.sleep(HEARTBEAT_S)

    def stop_heartbeat(self) -> None:
        """Stop telling the loop the console lives (what a crashed console does)."""
        self._beating.clear()

    @property
    def alive(self) -> bool:
        """True while the control process runs."""
        return self.process is not None and self.process.is_alive()

    @property
    def exitcode(self) -> int | None:
        return None if self.process is None else self.process.exitcode

    def status(self) -> dict:
        """What the console shows about the loop process."""
        ring = self.ring
        return {
            "alive": self.alive,
            "pid": self.info.get("pid"),
            "exitcode": self.exitcode,
            "state": ProcessState.NAMES[ring.state] if ring is not None else "absent",
            "rows_published": ring.published if ring is not None else 0,
            "realtime_priority": self.info.get("realtime_priority", False),
            "lateness_histogram": ring.histogram() if ring is not None else {},
        }

    def reader(self) -> TelemetryReader:
        """A new telemetry reader positioned at the newest row."""
        if self.ring is None:
            raise ControlProcessDown("no control process was started")
        return TelemetryReader(self.ring)

    # -- commands --------------------------------------------------------------------

    def send(self, command: object, timeout: float = 2.0) -> cmd.Reply:
        """Send one command and wait for its reply; raises ``CommandRejected`` on refusal."""
        with self._lock:
            if not self.alive:
                raise ControlProcessDown(self._down_reason())
            envelope = cmd.Envelope(next(self._ids), command)
            try:
                self._commands.send(envelope)
            except (BrokenPipeError, OSError) as exc:
                raise ControlProcessDown(self._down_reason()) from exc
            deadline = time.monotonic() + timeout
            while True:
                if self._replies.poll(0.01):
                    try:
                        reply = self._replies.recv()
                    except EOFError:
                        raise ControlProcessDown(self._down_reason()) from None
                    if reply.id == envelope.id:
                        break
                elif not self.alive:
                    raise ControlProcessDown(self._down_reason())
                elif time.monotonic() > deadline:
                    raise ControlProcessDown("the control process did not answer in time")
        if not reply.ok:
            raise CommandRejected(reply.error)
        return reply

    def _down_reason(self) -> str:
        code = self.exitcode
        return f"the control process is not running (exit code {code})"

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the arms, end the process, release the ring."""
        if self.alive:
            try:
                self.send(cmd.Shutdown(), timeout=timeout)
            except HaptwinError:
                pass
            self.process.join(timeout)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(1.0)
        self._beating.clear()
        if self.ring is not None:
            self.ring.close()
            self.ring = None

    def __enter__(self) -> ControlSupervisor:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
