"""The telemetry ring: one writer (the control loop), any number of polling readers.

Shared memory holds a small header and ``capacity`` rows of ``WIDTH`` float64. The
writer copies a row into slot ``seq % capacity`` and then publishes it by storing
``seq + 1``: no system call, no allocation. A reader copies every row from its cursor
up to the published count and re-reads the count afterwards; rows the writer may have
overwritten meanwhile, or that were overwritten before the reader came, are reported
as lost (the reader was lapped) instead of being returned.

The header also carries the console's heartbeat (so that the loop notices a dead
console), the control process's pid and state, the loop's lateness histogram, and the
console's e-stop word: a count the console raises (``estop``) and the loop acts on when
it changes, writing back the count it acted on and the tick whose row first shows the
latch (``ack_estop``). No lock and no pipe stands between a press and the loop, as with
the lab link's e-stop count (``lab_link``).
"""

from __future__ import annotations

from multiprocessing import shared_memory

import numpy as np

from haptwin.control.ipc.layout import WIDTH
from haptwin.control.ipc.segment import HeaderedSegment, HeaderWord
from haptwin.errors import HaptwinError

MAGIC = 0x48415054  # "HAPT"
VERSION = 1
_INT_HEADER = 16
_FLOAT_HEADER = 32
_HEADER_BYTES = 8 * (_INT_HEADER + _FLOAT_HEADER)
# int header slots
_MAGIC, _VERSION, _WIDTH, _CAPACITY, _SEQ, _PID, _STATE = range(7)
_ESTOPS, _ESTOPS_SEEN, _ESTOP_TICK = 7, 8, 9
_LATE_BEATS, _WORST_BEAT_MS = 10, 11
_RAMP_OUTCOME, _RAMP_TICKS, _RAMP_SPEED_URAD = 12, 13, 14
# float header slots (0: the heartbeat, segment.HEARTBEAT_SLOT)
_HISTOGRAM = 1  # .. 1 + len(LATENESS_BINS_US)

#: Rows a ring holds by default: 32,768 ticks, about 33 s at 1 kHz (41 MB). The console's
#: recorder polls every 50 ms; a loaded 2-core machine once stalled it past an 8,192-row
#: ring (8.2 s), so the ring leaves it four times that.
RING_ROWS = 32768

#: Upper edges [µs] of the lateness histogram bins; the last bin holds the rest.
LATENESS_BINS_US = (10, 20, 50, 100, 200, 500, 1000, 2000, 5000)


class RingError(HaptwinError):
    """The shared-memory ring is missing or does not match this version."""


class RingClosed(RingError):
    """The ring was released (its control process stopped); nothing more can be read."""


class ProcessState:
    """Values of the ring's control-process state slot."""

    STARTING, RUNNING, STOPPING, EXITED = 0, 1, 2, 3
    NAMES = ("starting", "running", "stopping", "exited")


class TelemetryRing(HeaderedSegment):
    """A mapped ring; ``create`` it (console side) or ``attach`` to it (control side)."""

    KIND, MISSING = "telemetry ring", RingError

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        super().__init__(shm, owner, _INT_HEADER, _FLOAT_HEADER)
        buf = shm.buf
        if self._int[_MAGIC] != MAGIC or self._int[_VERSION] != VERSION:
            raise RingError(f"shared memory {shm.name} is not a haptwin telemetry ring v{VERSION}")
        if self._int[_WIDTH] != WIDTH:
            raise RingError(f"ring rows have {self._int[_WIDTH]} columns, this haptwin {WIDTH}")
        self.capacity = int(self._int[_CAPACITY])
        self.rows = np.ndarray(
            (self.capacity, WIDTH), dtype=np.float64, buffer=buf, offset=_HEADER_BYTES
        )
        self._histogram = self._float[_HISTOGRAM : _HISTOGRAM + len(LATENESS_BINS_US) + 1]

    @classmethod
    def create(cls, capacity: int = RING_ROWS, name: str | None = None) -> TelemetryRing:
        """A new ring with room for ``capacity`` rows (``RING_ROWS`` by default)."""
        size = _HEADER_BYTES + 8 * capacity * WIDTH
        shm = shared_memory.SharedMemory(name=name, create=True, size=size)
        header = np.ndarray((_INT_HEADER,), dtype=np.int64, buffer=shm.buf)
        header[:] = 0
        np.ndarray((_FLOAT_HEADER,), dtype=np.float64, buffer=shm.buf, offset=8 * _INT_HEADER)[
            :
        ] = 0
        header[_MAGIC], header[_VERSION], header[_WIDTH], header[_CAPACITY] = (
            MAGIC,
            VERSION,
            WIDTH,
            capacity,
        )
        return cls(shm, owner=True)

    # -- writer ----------------------------------------------------------------------

    def write(self, row: np.ndarray) -> None:
        """Publish one row (WIDTH,)."""
        seq = int(self._int[_SEQ])
        self.rows[seq % self.capacity] = row
        self._int[_SEQ] = seq + 1

    def count_lateness(self, lateness_us: float) -> None:
        """Add one tick to the lateness histogram."""
        for i, edge in enumerate(LATENESS_BINS_US):
            if lateness_us < edge:
                self._histogram[i] += 1
                return
        self._histogram[-1] += 1

    # -- shared state ----------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """True once ``close`` has released the ring."""
        return self._int is None

    @property
    def published(self) -> int:
        """Rows written since the ring was created; ``RingClosed`` once it is released."""
        if self._int is None:
            raise RingClosed(
                f"the telemetry ring {self.shm.name} was closed (the control process stopped)"
            )
        return int(self._int[_SEQ])

    pid = HeaderWord(_PID, doc="The loop's process id.", writable=True)
    state = HeaderWord(_STATE, doc="The loop's ``ProcessState``.", writable=True)

    # -- the console's e-stop word ---------------------------------------------------

    def estop(self) -> int:
        """Ask the loop for a latched damped stop (called by the console); the count to
        wait for in ``estops_seen``."""
        self._int[_ESTOPS] += 1
        return int(self._int[_ESTOPS])

    estops = HeaderWord(_ESTOPS, doc="E-stops the console asked for since the ring was created.")

    def ack_estop(self, count: int, tick: int) -> None:
        """The loop acted on e-stop ``count``: rows from ``tick`` on show the latch
        (called by the loop; the tick is written first, so a reader of the count finds it)."""
        self._int[_ESTOP_TICK] = tick
        self._int[_ESTOPS_SEEN] = count

    estops_seen = HeaderWord(_ESTOPS_SEEN, doc="The e-stop count the loop last acted on.")
    estop_tick = HeaderWord(
        _ESTOP_TICK, doc="The tick whose row first showed the e-stop the loop last acted on."
    )

    # -- the console's heartbeat during start-up (``control.arm.console_watch``) ----------

    def report_late_beats(self, late: int, worst_age_s: float) -> None:
        """The loop's count of late console heartbeats during its start-up grace, and
        the oldest [s] (called by the loop)."""
        self._int[_WORST_BEAT_MS] = round(worst_age_s * 1e3)
        self._int[_LATE_BEATS] = late

    @property
    def late_beats(self) -> dict[str, float]:
        """Late console heartbeats during the loop's start-up grace: how many checks
        found one late and the oldest age [s] (reported, not a fault)."""
        return {
            "late_at_startup": int(self._int[_LATE_BEATS]),
            "worst_age_s": int(self._int[_WORST_BEAT_MS]) / 1e3,
        }

    # -- how the process's damped-stop ramp ended (``control.arm.stop_ramp``) -------------

    def report_ramp(self, outcome: int, ticks: int, speed: float) -> None:
        """The loop's last word: its ramp's outcome code, length [ticks] and the
        fastest joint at its end [rad/s] (called by the loop as it exits)."""
        self._int[_RAMP_TICKS] = ticks
        self._int[_RAMP_SPEED_URAD] = round(min(speed, 1e6) * 1e6)
        self._int[_RAMP_OUTCOME] = outcome

    @property
    def ramp(self) -> tuple[int, int, float]:
        """(outcome code, ticks, fastest joint [rad/s]) of the ramp the loop ended with;
        outcome 0 while it has not ended."""
        return (
            int(self._int[_RAMP_OUTCOME]),
            int(self._int[_RAMP_TICKS]),
            int(self._int[_RAMP_SPEED_URAD]) / 1e6,
        )

    def histogram(self) -> dict[str, int]:
        """Lateness histogram: bin label → ticks."""
        labels = [f"<{e}us" for e in LATENESS_BINS_US] + [f">={LATENESS_BINS_US[-1]}us"]
        return {label: int(v) for label, v in zip(labels, self._histogram, strict=True)}

    def close(self) -> None:
        """Unmap; the owner also removes the segment."""
        self.rows = self._histogram = None  # release buffer views
        self._release()


class TelemetryReader:
    """Polls a ring from its own cursor; starts at the newest row."""

    def __init__(self, ring: TelemetryRing) -> None:
        self.ring = ring
        self.cursor = ring.published
        #: Rows that were overwritten before this reader copied them.
        self.lost = 0

    def poll(self, max_rows: int | None = None) -> np.ndarray:
        """Every row published since the last poll, oldest first, as a copy (n, WIDTH).

        ``RingClosed`` once the ring is released."""
        ring = self.ring
        end = ring.published
        start = self.cursor
        oldest = end - ring.capacity
        if start < oldest:
            self.lost += oldest - start
            start = oldest
        if max_rows is not None and end - start > max_rows:
            start = end - max_rows
        idx = np.arange(start, end) % ring.capacity
        rows = ring.rows[idx]  # fancy indexing copies
        after = ring.published
        overwritten = after - ring.capacity - start  # slots reused while we copied
        if overwritten > 0:
            self.lost += overwritten
            rows = rows[overwritten:]
        self.cursor = end
        return rows

    def latest(self) -> np.ndarray | None:
        """The newest row (a copy), or ``None`` before the first; ``RingClosed`` once the
        ring is released."""
        n = self.ring.published
        if n == 0:
            return None
        row = self.ring.rows[(n - 1) % self.ring.capacity].copy()
        if self.ring.published - n >= self.ring.capacity:
            return None  # overwritten while copying; the caller polls again
        return row
