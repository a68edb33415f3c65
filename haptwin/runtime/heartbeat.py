"""The console's heartbeat, beaten by a small process of its own.

A loop process (the simulation's control process, a real arm's process) latches
``server_lost`` and ends through its damped-stop ramp when the console's heartbeat in
shared memory is older than ``server_timeout_s`` (3 s). A thread of the console beating
it needs Python's interpreter lock. On a busy machine a console that is importing, or
building its 3D scene in C code, can hold that lock for seconds. Its heartbeat then
came late, and the loop stopped a console that was alive (issue 30, "supervision under
load").

So the beat is written by this module's process (``python -m haptwin.runtime.heartbeat``),
which does nothing else and runs at a raised priority. It writes the time
(``time.monotonic``, one clock for all processes) into every heartbeat word it is given
(``(path, byte offset)`` of a float64 in a ``/dev/shm`` segment) every ``BEAT_S``, for
as long as the console lives:

- the console's own thread pulses it, one byte down a pipe every ``BEAT_S``; while a
  pulse came within ``HUNG_S``, it beats. A console whose interpreter hangs is lost
  ``HUNG_S`` + ``server_timeout_s`` after its last pulse;
- the pipe's end of file (the console ended, however it ended: SIGKILL too; or it
  stopped its heartbeat, ``HeartbeatProcess.stop``) ends this process at once. The
  loops then see the silence after ``server_timeout_s``.
"""

from __future__ import annotations

import mmap
import os
import select
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable

#: How often [s] the heartbeat is written, and the console's thread pulses.
BEAT_S = 0.2
#: How long [s] the heartbeat goes on without a pulse from the console's thread: a
#: starved console is not a lost one; a hung one is, this much later.
HUNG_S = 10.0
#: The nice value of the heartbeat process (raised priority, when allowed).
NICE = -10


def shm_path(name: str) -> str:
    """The file of the POSIX shared memory segment ``name`` (Linux: ``/dev/shm``)."""
    return os.path.join("/dev/shm", name.lstrip("/"))


class HeartbeatProcess:
    """The process that beats ``words`` (``(shm name, byte offset)`` of each heartbeat
    float64) while the console pulses it (``pulse``)."""

    def __init__(self, words: list[tuple[str, int]]) -> None:
        args = [arg for name, offset in words for arg in (shm_path(name), str(offset))]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "haptwin.runtime.heartbeat", *args],
            stdin=subprocess.PIPE,
            close_fds=True,
        )

    def pulse(self) -> bool:
        """The console's thread is alive; False once the heartbeat process is gone."""
        try:
            self.proc.stdin.write(b".")
            self.proc.stdin.flush()
            return True
        except (BrokenPipeError, OSError, ValueError):
            return False

    def stop(self) -> None:
        """No more beats: the loops see the console's silence (what a crash does)."""
        try:
            self.proc.stdin.close()
        except (BrokenPipeError, OSError):
            pass
        try:
            self.proc.wait(2.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(2.0)


class ConsoleHeartbeat:
    """The console's side: its heartbeat process for ``words`` and the thread that
    pulses it every ``BEAT_S`` (at ``priority``: SCHED_FIFO, else the nice value, as
    ``runtime.realtime.raise_this_thread`` takes them). Should the process not start
    or end on its own, the thread calls ``fallback`` (each word's own ``beat``) instead."""

    def __init__(
        self,
        words: list[tuple[str, int]],
        fallback: Callable[[], None],
        priority: tuple[int, int],
    ) -> None:
        self.words, self.fallback, self.priority = words, fallback, priority
        self._running = threading.Event()
        self._thread: threading.Thread | None = None
        self._process: HeartbeatProcess | None = None

    def start(self) -> None:
        """Beat (again, after ``stop``)."""
        if self._process is None or self._process.proc.poll() is not None:
            try:
                self._process = HeartbeatProcess(self.words)
            except OSError:
                self._process = None  # the thread beats itself
        self._running.set()
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._pulse, name="haptwin-heartbeat")
            self._thread.daemon = True
            self._thread.start()

    def _pulse(self) -> None:
        from haptwin.runtime.realtime import raise_this_thread

        raise_this_thread(*self.priority)
        while self._running.is_set():
            process = self._process
            if process is None or not process.pulse():
                self.fallback()
            time.sleep(BEAT_S)

    def stop(self) -> None:
        """No more beats (an orderly end, or what a crashed console does)."""
        self._running.clear()
        if self._process is not None:
            self._process.stop()
            self._process = None
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(2 * BEAT_S + 1.0)


def _quiet() -> None:
    """Ctrl-C is the console's to handle (the pipe's end of file ends this process);
    a raised priority when this user may have one."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(NICE)
    except OSError:
        pass


def beat(words: list[tuple[str, int]], pulses: int) -> None:
    """Write the time into each heartbeat word every ``BEAT_S`` while a pulse came on
    file descriptor ``pulses`` within ``HUNG_S``; return at its end of file."""
    maps = []
    for path, offset in words:
        with open(path, "r+b") as f:
            maps.append((mmap.mmap(f.fileno(), 0), offset))
    pulsed = time.monotonic()
    while True:
        ready, _, _ = select.select([pulses], [], [], BEAT_S)
        now = time.monotonic()
        if ready:
            if not os.read(pulses, 4096):
                return  # the console ended, or stopped its heartbeat
            pulsed = now
        if now - pulsed < HUNG_S:
            for mm, offset in maps:
                struct.pack_into("=d", mm, offset, now)


def main(argv: list[str]) -> int:
    _quiet()
    words = [(argv[i], int(argv[i + 1])) for i in range(0, len(argv) - 1, 2)]
    try:
        beat(words, sys.stdin.fileno())
    except (OSError, ValueError) as exc:  # a segment gone: the console has ended it
        print(f"haptwin heartbeat: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
