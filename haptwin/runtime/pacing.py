"""Tick pacing and loop health.

``live``: wall-clock ticks. Sleep until ``spin`` before the deadline, then spin on
the clock to it. The default spins the whole wait: measured here, a tick that follows
a sleep computes about twice as slowly (≈ 300-350 µs instead of ≈ 150 µs in batch: the
idle core loses its caches and clock), which leaves too little of the 1 ms period on a
shared 2-core machine; spinning costs one core. ``spin=0.0003`` sleeps, then spins
the last 300 µs (PLATFORM-NOTES): the control process uses it, because at SCHED_FIFO
priority a task that never sleeps is throttled by the kernel for 50 ms a second. Each deadline
advances by one period, so a late tick is counted, not caught up in a burst;
deadlines already past when a tick starts count as missed and are skipped.
``batch``: no waiting; ticks follow each other as fast as the computation allows.

Two live pacing modes (``PACING_MODES``): ``shared`` (the default) sleeps, then spins
the last ``spin`` seconds, and shares its CPU; ``dedicated`` spins the whole wait
(``spin=None``) at ``SCHED_FIFO`` on a CPU of its own with the kernel's real-time
throttle lifted or on an isolated CPU (``runtime.dedicated_core``): it never sleeps,
so no late timer wake-up can make it late.
"""

from __future__ import annotations

import time
from collections import deque

#: A tick that starts more than this late [s] counts as late.
LATE_S = 0.0005
#: This many late ticks within ``OVERRUN_WINDOW`` ticks is an overrun: the loop cannot
#: keep up (sustained), as opposed to the machine's sporadic hiccups, which a shared
#: 2-core machine has a few of per second when a browser renders the console.
OVERRUN_LATE_TICKS = 10
OVERRUN_WINDOW = 100
#: Live pacing modes: sleep then spin on a shared CPU, or spin on a dedicated one.
SHARED, DEDICATED = "shared", "dedicated"
PACING_MODES = (SHARED, DEDICATED)
#: What the simulated loop does on an overrun: ``latch`` a stop (the default, as the
#: robot's own library aborts a loop that misses its packets) or ``report`` it only
#: (late ticks counted in the loop's health; for a simulation on a busy machine, where
#: nothing moves that a late tick could endanger).
LATCH, REPORT = "latch", "report"
OVERRUN_POLICIES = (LATCH, REPORT)


class Pacer:
    """Waits for each tick's deadline and keeps the loop's health counters.

    Args:
        period: tick length [s].
        live: wall-clock pacing (else batch).
        spin: how long before the deadline [s] sleeping gives way to spinning; ``None``
            spins the whole wait.
    """

    def __init__(self, period: float = 0.001, live: bool = True, spin: float | None = None) -> None:
        self.period = period
        self.live = live
        self.spin = spin
        self.ticks = 0
        self.late_ticks = 0
        self.missed_ticks = 0
        self.lateness = 0.0
        self._next: float | None = None
        self._recent_late: deque[int] = deque()

    def wait(self) -> float:
        """Block until this tick's deadline; returns its lateness [s] (0 in batch)."""
        self.ticks += 1
        if not self.live:
            self.lateness = 0.0
            return 0.0
        clock = time.perf_counter
        if self._next is None:
            self._next = clock()
        deadline = self._next
        if self.spin is not None:
            remaining = deadline - clock() - self.spin
            if remaining > 0:
                time.sleep(remaining)
        while clock() < deadline:
            pass
        lateness = clock() - deadline
        if lateness > self.period:
            skipped = int(lateness // self.period)
            self.missed_ticks += skipped
            deadline += skipped * self.period
        self._next = deadline + self.period
        if lateness > LATE_S:
            self.late_ticks += 1
            self._recent_late.append(self.ticks)
        while self._recent_late and self._recent_late[0] <= self.ticks - OVERRUN_WINDOW:
            self._recent_late.popleft()
        self.lateness = lateness
        return lateness

    def forget_late(self) -> None:
        """Forget the recent late ticks (an explicit reset cleared a latched overrun: the
        late ticks behind it must not latch it again); the deadlines go on as they were,
        so a late tick after it still counts."""
        self._recent_late.clear()

    @property
    def overrun(self) -> bool:
        """True when the loop has been late too often lately."""
        return len(self._recent_late) >= OVERRUN_LATE_TICKS
