"""What the console needs of whatever runs the arms' loops (``Supervisor``), and what the
simulation's supervisor (``supervisor.ControlSupervisor``, one control process) and the
lab's (``lab_supervisor.LabSupervisor``, one process per arm) do alike
(``SupervisorBase``): beat the console's heartbeat into the words their loops watch, send
a command and wait for its reply, read the ring the console shows, end a child process,
and run as a context manager that always ends through ``stop`` (the loops' damped-stop
ramp)."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

from haptwin.control.arm.latched import latched_faults
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import FAULT_BITS, field, unbits
from haptwin.control.ipc.ring import TelemetryReader, TelemetryRing
from haptwin.errors import HaptwinError
from haptwin.runtime.heartbeat import ConsoleHeartbeat
from haptwin.task.layout_edit import edited_layout

if TYPE_CHECKING:
    from haptwin.runtime.process import ProcessConfig

#: The heartbeat's SCHED_FIFO priority (below the loops' 50) and fallback nice value: a
#: console starved by a loaded machine must not look dead to its loops.
HEARTBEAT_FIFO, HEARTBEAT_NICE = 5, -5


def with_layout_edit(config: ProcessConfig, command: object) -> ProcessConfig:
    """``config`` with the task's layout as ``command`` left it, if it edited an obstacle
    (and the process applied it): a process started again after a lost one
    (``restart``) then keeps the console's obstacles, as it keeps its link."""
    if not isinstance(command, cmd.AddObstacle | cmd.MoveObstacle | cmd.RemoveObstacle):
        return config
    sim = config.sim
    try:
        layout = edited_layout(sim.scene.layout, command)
    except HaptwinError:  # not this layout's edit: the process's layout stands
        return config
    scene = dataclasses.replace(sim.scene, layout=layout)
    return dataclasses.replace(config, sim=dataclasses.replace(sim, scene=scene))


def row_latched(row) -> list[str]:
    """The faults latched on either arm in telemetry ``row`` (master's first)."""
    if row is None:
        return []
    master, slave = (unbits(field(row, f"faults_{s}"), FAULT_BITS) for s in ("m", "s"))
    return latched_faults(master, slave)[0]


class ControlProcessDown(HaptwinError):
    """The control process (or the arm process commands go to) is not running; commands
    are refused."""


class Supervisor(Protocol):
    """What the console (``server.app.create_app``), the recorder and the CLI use of the
    processes that run the arms: the simulation's or the lab's, alike."""

    #: the coupling and the task (``config.sim.scene``), for the console's first state
    config: ProcessConfig

    def start(self, timeout: float = ...) -> None: ...
    def stop(self, timeout: float = ...) -> None: ...
    def restart(self, timeout: float = ...) -> dict: ...
    @property
    def alive(self) -> bool: ...
    @property
    def exitcode(self) -> int | None: ...
    @property
    def ring(self) -> TelemetryRing | None: ...
    def latched(self) -> list[str]: ...
    def reason(self) -> str: ...
    def status(self) -> dict: ...
    def reader(self) -> TelemetryReader: ...
    def send(self, command: object, timeout: float = ...) -> cmd.Reply: ...
    def estop(self, timeout: float = ...) -> cmd.Reply: ...
    def link_settings(self) -> dict | None: ...
    def stop_heartbeat(self) -> None: ...


class SupervisorBase:
    """The console's side of the processes that run the arms' loops (a ``Supervisor``).

    A subclass that takes commands sets ``_ids`` (an ``itertools.count``) and the pipe
    ends ``_commands`` (to its process) and ``_replies`` (from it), and gives ``ring``,
    the telemetry ring the console shows."""

    _heartbeat: ConsoleHeartbeat | None = None
    ring: TelemetryRing | None

    def start(self, timeout: float = 60.0) -> None:
        raise NotImplementedError

    def stop(self, timeout: float = 5.0) -> None:
        raise NotImplementedError

    def latched(self) -> list[str]:
        """The stops latched on either arm in the newest telemetry row of ``ring``."""
        ring = self.ring
        return row_latched(TelemetryReader(ring).latest() if ring is not None else None)

    def _reader_of(self, ring: TelemetryRing | None, what: str) -> TelemetryReader:
        """A new telemetry reader of ``ring`` at its newest row; ``ControlProcessDown``
        ("no ``what`` was started") without one."""
        if ring is None:
            raise ControlProcessDown(f"no {what} was started")
        return TelemetryReader(ring)

    def _beat_into(self, words: Sequence[tuple[str, int]], beat_here: Callable[[], None]) -> None:
        """Beat into ``words`` (segment, offset) from the heartbeat process, started anew
        for new words (``beat_here``: the beat from this process, without one)."""
        words = list(words)
        if self._heartbeat is None or self._heartbeat.words != words:
            if self._heartbeat is not None:
                self._heartbeat.stop()
            self._heartbeat = ConsoleHeartbeat(words, beat_here, (HEARTBEAT_FIFO, HEARTBEAT_NICE))
        self._heartbeat.start()

    def _round_trip(
        self,
        command: object,
        timeout: float,
        alive: Callable[[], bool],
        down: Callable[[], str],
        late: str,
    ) -> cmd.Reply:
        """Send ``command`` down the command pipe and wait at most ``timeout`` [s] for
        the reply with its id; ``ControlProcessDown`` with ``down()`` if the pipe breaks
        or the process ends (``alive``), with ``late`` if no reply came in time. The
        caller holds its lock: one command in flight at a time."""
        envelope = cmd.Envelope(next(self._ids), command)
        try:
            self._commands.send(envelope)
        except (BrokenPipeError, OSError) as exc:
            raise ControlProcessDown(down()) from exc
        deadline = time.monotonic() + timeout
        while True:
            if self._replies.poll(0.01):
                try:
                    reply = self._replies.recv()
                except EOFError:
                    raise ControlProcessDown(down()) from None
                if reply.id == envelope.id:
                    return reply
            elif not alive():
                raise ControlProcessDown(down())
            elif time.monotonic() > deadline:
                raise ControlProcessDown(late)

    def stop_heartbeat(self) -> None:
        """Stop telling the loops the console lives (what a crashed console does)."""
        if self._heartbeat is not None:
            self._heartbeat.stop()

    @staticmethod
    def _end(proc: mp.process.BaseProcess, timeout: float) -> None:
        """Wait ``timeout`` [s] for ``proc`` to end through its ramp, then terminate it."""
        proc.join(timeout)
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
