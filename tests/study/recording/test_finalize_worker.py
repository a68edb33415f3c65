"""The trial finalize worker ends with the process that started it (``finalize_worker``)."""

import multiprocessing as mp
import time

from haptwin.study.recording import finalize_worker


def _console_in_a_child() -> None:
    """What a console does in a child process of its own: it starts the worker and
    waits until the worker has imported what it needs, then returns (its process exits)."""
    future = finalize_worker.start()
    assert future is not None and future.result(timeout=300)


def test_a_child_process_that_started_the_worker_exits_without_waiting_for_it():
    child = mp.get_context("spawn").Process(target=_console_in_a_child)
    child.start()
    start = time.monotonic()
    child.join(120)
    alive = child.is_alive()
    if alive:
        child.kill()
        child.join(10)
    # Before: the child joined its non-daemon worker, which waited for the child to end.
    assert not alive, f"still running {time.monotonic() - start:.0f} s after its target"
    assert child.exitcode == 0
