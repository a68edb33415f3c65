"""Start, watch and stop the control process from the console side.

The supervisor owns the telemetry ring for as long as the console runs: a control
process that is lost (it stopped itself when the console's heartbeat was late, or it
died) can be replaced with ``restart`` without restarting the console. The new process
writes to the same ring and starts in the damped stop, with the lost one's faults
latched (or the e-stop when it had none): the operator's reset releases it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import logging
import multiprocessing as mp
import signal
import threading
import time
from collections.abc import Iterator

from haptwin.control.arm.latched import StopLatched
from haptwin.control.arm.stop_ramp import NOT_AT_REST, ramp_words
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.lab_link import Motion, Phase
from haptwin.control.ipc.layout import field
from haptwin.control.ipc.ring import ProcessState, TelemetryReader, TelemetryRing
from haptwin.control.link.delay import LinkConfig
from haptwin.errors import HaptwinError, StateConflict
from haptwin.runtime.heartbeat import BEAT_S
from haptwin.runtime.process import ProcessConfig, Resume, control_main
from haptwin.runtime.supervisor_base import (
    ControlProcessDown,
    SupervisorBase,
    row_latched,
    with_layout_edit,
)

log = logging.getLogger(__name__)

#: How often [s] the console tells the loop it is alive (``runtime.heartbeat``).
HEARTBEAT_S = BEAT_S
#: How often [s] an e-stop looks whether the loop has acted on it (a tick is 1 ms).
ESTOP_POLL_S = 0.0002


class CommandRejected(HaptwinError):
    """The control process refused a command; nothing changed."""


class CommandConflict(CommandRejected, StateConflict):
    """The control process refused a command for the state it met (a trial armed, the
    autopilot driving); nothing changed (the API's 409)."""


class StillRunning(HaptwinError):
    """A restart was asked for while the control process runs; nothing changed."""


def row_phases(row) -> dict[str, dict[str, str]]:
    """Each arm's lifecycle phase in telemetry ``row`` (``{}`` without one)."""
    if row is None:
        return {}
    out = {}
    for role, suffix in (("master", "m"), ("slave", "s")):
        code = int(field(row, f"phase_{suffix}"))
        motion = int(field(row, f"awaiting_{suffix}"))
        out[role] = {
            "phase": Phase(code).label if code in Phase._value2member_map_ else "?",
            "awaiting": Motion(motion).label if motion in Motion._value2member_map_ else "?",
        }
    return out


def loop_status(supervisor) -> dict:
    """What either supervisor reports of its loop process(es) and their telemetry ring,
    in one shape (``ControlSupervisor``, ``lab_supervisor.LabSupervisor``)."""
    ring = supervisor.ring
    return {
        "alive": supervisor.alive,
        "reason": supervisor.reason(),
        "ring": ring.name if ring is not None else None,
        "pid": supervisor.info.get("pid"),
        "exitcode": supervisor.exitcode,
        "state": ProcessState.NAMES[ring.state] if ring is not None else "absent",
        "rows_published": ring.published if ring is not None else 0,
        "realtime_priority": supervisor.info.get("realtime_priority", False),
        "lateness_histogram": ring.histogram() if ring is not None else {},
        # a console heartbeat late while the loop started: reported, not a fault
        "heartbeat": ring.late_beats if ring is not None and not ring.closed else {},
        # how an ended process's damped-stop ramp ended ("" while it runs)
        "ramp": ramp_words(*ring.ramp) if ring is not None and not ring.closed else "",
    }


def rejected(reply: cmd.Reply) -> HaptwinError:
    """The exception for a refused ``reply``: ``StopLatched`` when a stop is latched."""
    latched = reply.data.get("latched") if reply.data else None
    if latched:
        exc = StopLatched(latched)
        exc.args = (reply.error,)  # the control process's own words name the arms
        return exc
    if reply.data and reply.data.get("conflict"):
        return CommandConflict(reply.error)
    return CommandRejected(reply.error)


@contextlib.contextmanager
def children_ignore_sigint() -> Iterator[None]:
    """Spawn with SIGINT ignored, so that a Ctrl-C while the child imports cannot raise
    ``KeyboardInterrupt`` there; the child installs its stop handlers first thing
    (``runtime.stop_signals``). Only the main thread may change handlers; elsewhere
    (a restart from the web server's threads) this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class ControlSupervisor(SupervisorBase):
    """Owns the telemetry ring and the command pipes of one control process."""

    def __init__(self, config: ProcessConfig | None = None) -> None:
        self.config = config or ProcessConfig()
        self.ring: TelemetryRing | None = None
        self.process: mp.process.BaseProcess | None = None
        self.info: dict = {}
        #: How the last process's damped-stop ramp ended, in words ("" before one ended).
        self.last_ramp = ""
        self._ids = itertools.count(1)
        self._lock = threading.RLock()
        #: Taken only around raising the ring's e-stop word (``estop``), never while
        #: waiting: no command, reader or stream holds it.
        self._estop_lock = threading.Lock()
        self._commands = self._replies = None

    # -- lifecycle -------------------------------------------------------------------

    def start(self, timeout: float = 60.0) -> None:
        """Spawn the control process and wait until its loop runs."""
        self.ring = TelemetryRing.create()
        self.ring.beat()
        self._spawn(None, timeout)

    def restart(self, timeout: float = 60.0) -> dict:
        """Start a new control process after the last one was lost; ``StillRunning`` if
        it runs. The new one writes to the same ring, keeps trial ids and ticks going,
        and starts in the damped stop with the lost one's faults latched (the e-stop if
        it had none): only a reset releases the arms. Returns the new ``status``."""
        with self._lock:
            if self.ring is None:
                raise ControlProcessDown("no control process was started")
            if self.alive:
                raise StillRunning("the control process is running; nothing to restart")
            last = TelemetryReader(self.ring).latest()
            faults = tuple(row_latched(last)) or ("estop",)
            resume = Resume(
                faults=faults,
                trial_id=int(field(last, "trial_id")) if last is not None else 0,
                tick=int(field(last, "tick")) if last is not None else -1,
            )
            if self.process is not None:
                self.process.join(1.0)
            self.ring.beat()
            self._spawn(resume, timeout)
        return self.status()

    def _spawn(self, resume: Resume | None, timeout: float) -> None:
        ctx = mp.get_context("spawn")
        for end in (self._commands, self._replies):
            if end is not None:
                end.close()  # the lost process's pipes
        cmd_recv, self._commands = ctx.Pipe(duplex=False)
        self._replies, reply_send = ctx.Pipe(duplex=False)
        self.process = ctx.Process(
            target=control_main,
            args=(self.config, self.ring.name, cmd_recv, reply_send, resume),
            name="haptwin-control",
            daemon=True,
        )
        with children_ignore_sigint():
            self.process.start()
        cmd_recv.close()
        reply_send.close()
        self._beat_into([self.ring.heartbeat_word], self.ring.beat)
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

    @property
    def alive(self) -> bool:
        """True while the control process runs."""
        return self.process is not None and self.process.is_alive()

    @property
    def exitcode(self) -> int | None:
        return None if self.process is None else self.process.exitcode

    def reason(self) -> str:
        """Why the control process is not running ("" while it runs)."""
        if self.alive:
            return ""
        if self.process is None:
            return "no control process was started"
        latched = self.latched()
        why = (
            "it stopped itself: the console's heartbeat was late (server_lost)"
            if "server_lost" in latched
            else f"exit code {self.exitcode}"
        )
        held = f"; the arms were left in the damped stop ({', '.join(latched)})" if latched else ""
        return f"the control process is not running ({why}){held}; restart it"

    def status(self) -> dict:
        """What the console shows about the loop process: ``loop_status``, the overrun
        policy and each simulated arm's phase."""
        ring = self.ring
        return {
            **loop_status(self),
            "overrun": self.config.overrun,  # latch | report (``ProcessConfig.overrun``)
            "arms": row_phases(TelemetryReader(ring).latest() if ring is not None else None),
        }

    def reader(self) -> TelemetryReader:
        """A new telemetry reader positioned at the newest row."""
        return self._reader_of(self.ring, "control process")

    # -- commands --------------------------------------------------------------------

    def estop(self, timeout: float = 2.0) -> cmd.Reply:
        """Latch the damped stop on both arms through the ring's e-stop word
        (``TelemetryRing.estop``), not the command pipe: no command in flight (a reset
        or a trial start waits for its reply under the command lock) and no other work
        of the console delays it. Returns once the loop has acted on it and published
        the row that shows it (as ``LabSupervisor.estop`` waits for the arms' records),
        so ``latched()`` and ``GET /api/state`` say so from then on, with that row's
        tick; ``ControlProcessDown`` when no control process runs, or none acts on it
        within ``timeout`` [s]."""
        ring = self.ring
        if ring is None or ring.closed or not self.alive:
            raise ControlProcessDown(self._down_reason())
        with self._estop_lock:
            count = ring.estop()
        deadline = time.monotonic() + timeout
        reader = TelemetryReader(ring)
        while True:
            if ring.closed:
                raise ControlProcessDown(self._down_reason())
            if ring.estops_seen >= count:
                tick = ring.estop_tick
                row = reader.latest()
                if row is not None and int(field(row, "tick")) >= tick:
                    return cmd.Reply(0, True, data={"tick": tick})
            if not self.alive:
                raise ControlProcessDown(self._down_reason())
            if time.monotonic() > deadline:
                raise ControlProcessDown("the control process did not take the e-stop in time")
            time.sleep(ESTOP_POLL_S)

    def send(self, command: object, timeout: float = 2.0) -> cmd.Reply:
        """Send one command and wait for its reply; raises ``CommandRejected`` on refusal.
        An ``EStop`` goes through the ring's e-stop word (``estop``)."""
        if isinstance(command, cmd.EStop):
            return self.estop(timeout)
        with self._lock:
            if not self.alive:
                raise ControlProcessDown(self._down_reason())
            reply = self._round_trip(
                command,
                timeout,
                alive=lambda: self.alive,
                down=self._down_reason,
                late="the control process did not answer in time",
            )
        if not reply.ok:
            raise rejected(reply)
        if isinstance(command, cmd.SetLink):  # a restarted process keeps the link
            self.config = dataclasses.replace(
                self.config, link=command.link_config(), passivity=command.passivity
            )
        self.config = with_layout_edit(self.config, command)  # and the obstacles
        return reply

    def link_settings(self) -> dict:
        """The simulated link's settings the control process runs with: one-way delay
        and jitter [ms], loss, passivity mode (``cmd.SetLink``)."""
        link = self.config.link or LinkConfig()
        return {**link.settings(), "passivity": self.config.passivity}

    def _down_reason(self) -> str:
        return self.reason() or "the control process is not running"

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the arms, end the process, release the ring."""
        if self.alive:
            try:
                self.send(cmd.Shutdown(), timeout=timeout)
            except HaptwinError:
                pass
            self._end(self.process, timeout)
        self.stop_heartbeat()
        if self.ring is not None:
            self.last_ramp = ramp_words(*self.ring.ramp)
            if self.ring.ramp[0] == NOT_AT_REST:
                log.warning("control process: %s", self.last_ramp)
            self.ring.close()
            self.ring = None
