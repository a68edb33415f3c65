"""Finalising trials in a worker process, off the console's interpreter lock.

Finalising a trial (Parquet, the Rerun recording, the measures: about 0.5 s of CPU for a
25 s trial on a quiet machine) in a thread of the console held the console's GIL in
many short stretches. On a loaded machine each hand-over of the GIL waits for the
holder to be scheduled again, so the recorder's thread, which must drain the telemetry
ring, stalled for seconds at a time (probe: a flush that takes 1 ms when quiet took up
to 12-23 s with a browser test running). One long-lived worker process, shared by every
recorder of the console, finalises instead; the recorder's finishing thread only waits
for it. It is started when the first recorder starts, so its imports are paid while the
first trial runs. If the worker cannot run (it died, or the machine refuses a process),
the trial is finalised in the console's process as before.

The worker is stopped as its console's process exits (``shutdown``, a finalizer of
``multiprocessing``'s exit). A console that runs in a child process of its own (``haptwin
bench``'s e-stop section) otherwise never ended: such a process joins its non-daemon
children before Python's exit handlers would stop the pool, and the worker waits for
its console to end.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.util
import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from haptwin.runtime.supervisor import children_ignore_sigint
from haptwin.study.recording.finalize import FinishedTrial, finalize_trial

_pool: ProcessPoolExecutor | None = None
_lock = threading.Lock()


#: How often [s] the worker checks that the console that started it still runs.
PARENT_CHECK_S = 1.0


def _init_worker(parent: int) -> None:
    """The worker finishes what it started when Ctrl-C reaches the process group (the
    console shuts it down), and exits when its console is gone, however it ended
    (a SIGKILL of the console leaves no one to shut it down)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK_S)
        os._exit(0)

    threading.Thread(target=watch, name="haptwin-parent-watch", daemon=True).start()


def _warm() -> bool:
    """Import what finalising needs (run once, at the worker's start)."""
    import haptwin.study.recording.rrd  # noqa: F401 - rerun, the model

    return True


def _finalize(finished: FinishedTrial, dt: float, replay: bool) -> FinishedTrial:
    finalize_trial(finished, dt, replay)
    return finished


def _worker_pool() -> ProcessPoolExecutor | None:
    global _pool
    with _lock:
        if _pool is None:
            try:
                _pool = ProcessPoolExecutor(
                    1,
                    mp_context=mp.get_context("spawn"),
                    initializer=_init_worker,
                    initargs=(os.getpid(),),
                )
            except OSError:
                return None
            # At this process's exit, before its children are joined, and before the
            # pool's queues close their feeder threads (their finalizers' priority is 10).
            multiprocessing.util.Finalize(None, shutdown, exitpriority=100)
        return _pool


def start() -> Future | None:
    """Start the worker now (it imports while the first trial runs); ``None`` if no
    worker can run."""
    pool = _worker_pool()
    try:
        # the worker is spawned here, ignoring a Ctrl-C while it imports (main thread)
        with children_ignore_sigint():
            return pool.submit(_warm) if pool is not None else None
    except (BrokenProcessPool, RuntimeError):
        _forget(pool)
        return None


def worker_pid() -> int | None:
    """The worker's process id, once it runs (diagnostics and tests)."""
    pool = _pool
    processes = getattr(pool, "_processes", None) or {}
    return next(iter(processes), None)


def finalize(finished: FinishedTrial, dt: float, replay: bool = True) -> None:
    """``finalize_trial`` in the worker process; fills ``finished`` the same way and
    raises what it raises. Falls back to this process if the worker cannot run."""
    pool = _worker_pool()
    future = None
    if pool is not None:
        try:
            future = pool.submit(_finalize, finished, dt, replay)
        except (BrokenProcessPool, RuntimeError):  # died, or shut down at exit
            _forget(pool)
    if future is not None:
        try:
            done = future.result()  # what finalize_trial raised, it raises here
        except BrokenProcessPool:
            _forget(pool)
        else:
            finished.files, finished.measures = done.files, done.measures
            finished.rows = done.rows
            return
    finalize_trial(finished, dt, replay)


def _forget(pool: ProcessPoolExecutor | None) -> None:
    global _pool
    with _lock:
        if pool is not None and _pool is pool:
            _pool = None
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)


def shutdown() -> None:
    """Stop the worker (after the finalisations under way)."""
    global _pool
    with _lock:
        pool, _pool = _pool, None
    if pool is not None:
        pool.shutdown(wait=True)
