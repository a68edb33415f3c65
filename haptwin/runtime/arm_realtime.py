"""An arm process's real-time set-up: pinned to its CPU, at ``SCHED_FIFO``, memory locked.

Run once at start-up, before torque control begins (``arm_process``), never per tick:

- pinned to the CPU the lab file names for the arm (``[master] cpu``), so that the
  scheduler never moves it, ideally onto an isolated CPU (``isolcpus``);
- ``SCHED_FIFO`` at ``FIFO_PRIORITY``: nothing at normal priority delays its tick, and
  the loop blocks in the driver's read between ticks, so it never starves the machine;
- ``mlockall`` (``runtime.realtime.lock_memory``): no page fault inside a tick.

Where real time is enforced (the default), each of the three that fails refuses the
start, named with how to fix it. With ``allow_no_rt`` (``--allow-no-rt``, franky-sim or
a rehearsal) ``SCHED_FIFO`` is asked for only if the process configuration wants it, a
refusal is reported rather than raised, and memory is not locked (a shared development
machine keeps its pages swappable). A CPU the file names that this machine cannot give
is refused in both cases: it is a wrong lab file, not a missing privilege.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from haptwin.control.drivers.errors import DriverError
from haptwin.runtime.realtime import fifo_priority, lock_memory

#: The arm processes' ``SCHED_FIFO`` priority (libfranka's own loop uses 99).
FIFO_PRIORITY = 80

_FIFO_FIX = (
    "allow rtprio 99 (as root: add '@realtime - rtprio 99' to /etc/security/limits.conf "
    "and the user to group realtime; haptwin doctor --config says how)"
)
_LOCK_FIX = "allow unlimited memlock ('@realtime - memlock unlimited' in limits.conf)"


def prepare_realtime(
    role: str,
    cpu: int | None,
    allow_no_rt: bool,
    want_fifo: bool = True,
    pin: Callable[[int, set[int]], None] = os.sched_setaffinity,
    fifo: Callable[[int], bool] = fifo_priority,
    lock: Callable[[], bool] = lock_memory,
) -> dict[str, Any]:
    """Pin, raise and lock this process; returns what it got: ``cpu`` (``None``: not
    pinned), ``realtime_priority`` and ``memory_locked``.

    Raises ``DriverError`` naming each part that failed and how to fix it, under
    enforced real time; naming the CPU, when it cannot be given, in either case.
    """
    got: dict[str, Any] = {"cpu": None, "realtime_priority": False, "memory_locked": False}
    if cpu is not None:
        try:
            pin(0, {cpu})
        except (OSError, ValueError) as exc:
            online = sorted(os.sched_getaffinity(0))
            raise DriverError(
                f"{role}: the lab file pins this arm to CPU {cpu}, which this machine "
                f"cannot give ({exc}); CPUs available here: {online}"
            ) from exc
        got["cpu"] = cpu
    missing = []
    if want_fifo or not allow_no_rt:
        got["realtime_priority"] = fifo(FIFO_PRIORITY)
        if not got["realtime_priority"]:
            missing.append(f"SCHED_FIFO priority {FIFO_PRIORITY} was refused: {_FIFO_FIX}")
    if not allow_no_rt:
        got["memory_locked"] = lock()
        if not got["memory_locked"]:
            missing.append(f"mlockall was refused: {_LOCK_FIX}")
    if missing and not allow_no_rt:
        raise DriverError(
            f"{role}: real time is enforced and this arm process could not get it: "
            + "; ".join(missing)
            + " (for franky-sim or a rehearsal only: --allow-no-rt)"
        )
    return got
