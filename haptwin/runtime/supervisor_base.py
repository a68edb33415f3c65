"""What the simulation's supervisor (``supervisor.ControlSupervisor``, one control process)
and the lab's (``lab_supervisor.LabSupervisor``, one process per arm) do alike: beat the
console's heartbeat into the words their loops watch, end a child process, and run as a
context manager that always ends through ``stop`` (the loops' damped-stop ramp)."""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Sequence

from haptwin.control.ipc import commands as cmd
from haptwin.errors import HaptwinError
from haptwin.runtime.heartbeat import ConsoleHeartbeat

#: The heartbeat's SCHED_FIFO priority (below the loops' 50) and fallback nice value: a
#: console starved by a loaded machine must not look dead to its loops.
HEARTBEAT_FIFO, HEARTBEAT_NICE = 5, -5


class ControlProcessDown(HaptwinError):
    """The control process (or the arm process commands go to) is not running; commands
    are refused."""


class SupervisorBase:
    """The console's side of the processes that run the arms' loops.

    A subclass that takes commands sets ``_ids`` (an ``itertools.count``) and the pipe
    ends ``_commands`` (to its process) and ``_replies`` (from it)."""

    _heartbeat: ConsoleHeartbeat | None = None

    def start(self, timeout: float = 60.0) -> None:
        raise NotImplementedError

    def stop(self, timeout: float = 5.0) -> None:
        raise NotImplementedError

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
