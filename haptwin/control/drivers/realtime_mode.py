"""Whether a driver asks libfranka to enforce real-time scheduling, and what it checks.

libfranka's ``RealtimeConfig.kEnforce`` refuses to connect on a kernel without
real-time support. It raises the scheduling priority only inside ``Robot::control``:
pylibfranka's ``readOnce``/``writeOnce`` path never does, so under enforcement the
drivers also refuse to start torque control in a process that is not running at
``SCHED_FIFO`` (``require_fifo``; the arm process sets it, ``runtime.arm_realtime``),
where they used to only report it.

A lab may run without real time only where it says so explicitly: ``--allow-no-rt``
on ``haptwin up``/``doctor``, or ``[realtime] allow_no_rt = true`` in the lab file
(franky-sim, a rehearsal without a person at the master). The drivers then connect
with ``kIgnore``, say so on stderr and in their ``info()``, and the console shows it in
red, since a robot driven that way stops with ``communication_constraints_violation``
whenever the machine is busy.
"""

from __future__ import annotations

import os
import sys

from haptwin.control.drivers.errors import DriverError

#: The flag of ``haptwin up`` and ``haptwin doctor`` that allows running without real time.
ALLOW_FLAG = "--allow-no-rt"

#: What a driver says while real time is not enforced.
WARNING = (
    f"{ALLOW_FLAG}: real-time scheduling is NOT enforced (libfranka kIgnore). "
    "For franky-sim or a rehearsal only; never with a person at the master."
)


def announce(name: str, allow_no_rt: bool) -> str:
    """The drivers' ``info()["realtime"]``; without enforcement, also said on stderr."""
    if not allow_no_rt:
        return "enforced"
    print(f"haptwin {name}: WARNING: {WARNING}", file=sys.stderr, flush=True)
    return f"NOT enforced ({ALLOW_FLAG})"


def require_fifo(name: str, allow_no_rt: bool) -> None:
    """Under enforcement, refuse torque control in a process not at ``SCHED_FIFO``."""
    if allow_no_rt:
        return
    try:
        fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
    except (AttributeError, OSError):
        fifo = False
    if not fifo:
        raise DriverError(
            f"{name}: real-time scheduling is enforced but this process does not run at "
            "SCHED_FIFO: allow rtprio 99 (haptwin doctor --config says how), or for "
            f"franky-sim or a rehearsal only, start with {ALLOW_FLAG}"
        )


def connect_hint(text: str) -> str:
    """A sentence for a connection error that libfranka's real-time check raised."""
    lowered = text.lower()
    if "realtime" in lowered or "real-time" in lowered or "real time" in lowered:
        return (
            " libfranka enforces real-time scheduling: run a PREEMPT_RT kernel and allow "
            "rtprio 99 and unlimited memlock (haptwin doctor --config says how), or for "
            f"franky-sim or a rehearsal only start with {ALLOW_FLAG}."
        )
    return ""
