"""Operating-system settings for the live loop: FIFO priority, locked memory, CPU wake-up.

Each asks the kernel for one thing and reports whether it got it; none raises, so
that the loop also runs where it is not permitted (no root, no such device).

- ``fifo_priority``: ``SCHED_FIFO`` so that ordinary processes cannot preempt the loop.
- ``raise_this_thread``: one thread of the console (the recorder, the heartbeat) at a low
  ``SCHED_FIFO`` priority, below the loop's, or a negative nice value where that is all
  that is permitted: measured under a browser test, Chromium's threads run at nice -8
  and the loop at FIFO 50, and a recorder thread at nice -5 got 6 % of a core.
- ``lock_memory``: ``mlockall(MCL_CURRENT | MCL_FUTURE)``, and glibc's ``mallopt`` told
  neither to return freed memory to the kernel nor to serve large blocks with fresh
  ``mmap`` s, so that the loop takes no page faults once running (measured: about 75
  minor faults a second without it, none with it). It makes the whole mapping resident:
  the control process then holds about 0.6 GB instead of 0.2 GB.
- ``CpuLatencyRequest``: a PM QoS request of 0 µs on ``/dev/cpu_dma_latency`` while the
  process holds it open: idle CPUs poll instead of halting, so a timer wake-up does not
  wait for a halted (virtual) CPU to be resumed. Idle CPUs then spin: it costs power (on
  a virtual machine, host CPU time) while the loop runs.
- ``single_threaded_blas``: numpy's and scipy's BLAS and OpenMP pools limited to one
  thread (threadpoolctl). A BLAS call that fans out to the pool's threads waits for all
  of them, and beside other busy processes one of them may not run for a whole
  scheduler slice: measured on a lab of two simulated arms on 2 cores, the master's
  coupling engage (the torque filter's Riccati solution, ``laws.torque_filter``)
  computed for 120-690 ms with OpenBLAS's two threads and for 2.4-3.1 ms with one. The
  loop's matrices are 14 × 14 at most; a pool only adds waiting.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import struct
import threading

#: mlockall flags (linux/mman.h).
MCL_CURRENT, MCL_FUTURE = 1, 2
#: mallopt parameters (malloc.h).
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: Largest value glibc accepts for M_MMAP_THRESHOLD on 64-bit (HEAP_MAX / 2) [bytes].
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


def single_threaded_blas() -> None:
    """Limit this process's BLAS and OpenMP thread pools to one thread, from now on."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)


def fifo_priority(priority: int = 50) -> bool:
    """Run this process at ``SCHED_FIFO`` ``priority`` at least; False if not permitted.

    A higher ``SCHED_FIFO`` priority already set is kept: libfranka sets 99 when it
    starts control under ``RealtimeConfig.kEnforce``, and lowering it would let other
    real-time tasks delay the robot's loop.
    """
    try:
        if (
            os.sched_getscheduler(0) == os.SCHED_FIFO
            and os.sched_getparam(0).sched_priority >= priority
        ):
            return True
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, PermissionError, OSError):
        return False


def raise_this_thread(fifo: int, nice: int) -> str:
    """Raise the calling thread alone (Linux schedules threads one by one): to
    ``SCHED_FIFO`` ``fifo``, else to nice ``nice``; say which (``"fifo 5"``, ``"nice -5"``,
    ``"normal"``). Threads and processes it starts later get the normal policy back
    (``SCHED_RESET_ON_FORK``), so that only this thread runs above the rest.
    """
    tid = threading.get_native_id()
    try:
        flags = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(tid, flags, os.sched_param(fifo))
        return f"fifo {fifo}"
    except (AttributeError, PermissionError, OSError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, tid, nice)
        return f"nice {nice}"
    except (AttributeError, PermissionError, OSError):
        return "normal"


def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name, use_errno=True) if name else None
    except OSError:
        return None


def lock_memory() -> bool:
    """Keep freed heap memory and lock every present and future page in RAM; False if
    the kernel refused the lock (no privilege, or a memory limit)."""
    libc = _libc()
    if libc is None or not hasattr(libc, "mlockall"):
        return False
    if hasattr(libc, "mallopt"):  # glibc: no trimming, no mmap per large block
        libc.mallopt(M_TRIM_THRESHOLD, ctypes.c_int(2**31 - 1))
        libc.mallopt(M_MMAP_THRESHOLD, ctypes.c_int(_MMAP_THRESHOLD_MAX))
    return libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0


class CpuLatencyRequest:
    """Ask for ``latency_us`` of CPU wake-up latency while this object is open.

    The kernel drops the request when the file is closed, also when the process dies.
    ``active`` says whether the request was granted (root and the device are needed).
    """

    def __init__(self, latency_us: int = 0) -> None:
        self.latency_us = latency_us
        self._fd: int | None = None
        try:
            fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
        except OSError:
            return
        try:
            os.write(fd, struct.pack("i", latency_us))
        except OSError:
            os.close(fd)
            return
        self._fd = fd

    @property
    def active(self) -> bool:
        """True while the request holds."""
        return self._fd is not None

    def close(self) -> None:
        """Withdraw the request."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
