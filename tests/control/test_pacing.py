"""Tick pacing on a fake clock: deterministic, whatever the machine is doing."""

import pytest

from haptwin.runtime import pacing
from haptwin.runtime.pacing import OVERRUN_LATE_TICKS, OVERRUN_WINDOW, Pacer


class FakeClock:
    """``perf_counter`` and ``sleep`` on simulated time; each clock read costs 1 µs."""

    def __init__(self) -> None:
        self.now = 100.0
        self.slept = 0.0

    def perf_counter(self) -> float:
        self.now += 1e-6
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept += seconds
        self.now += seconds

    def stall(self, seconds: float) -> None:
        """The tick's own work, or a hiccup of the machine."""
        self.now += seconds


@pytest.fixture
def clock(monkeypatch):
    fake = FakeClock()
    monkeypatch.setattr(pacing.time, "perf_counter", fake.perf_counter)
    monkeypatch.setattr(pacing.time, "sleep", fake.sleep)
    return fake


def test_batch_never_waits(clock):
    pacer = Pacer(live=False)
    for _ in range(1000):
        assert pacer.wait() == 0.0
    assert pacer.ticks == 1000 and pacer.late_ticks == 0 and clock.slept == 0.0


def test_live_ticks_keep_a_1ms_grid_sleeping_then_spinning(clock):
    pacer = Pacer(period=0.001, live=True, spin=0.0003)
    pacer.wait()
    starts = []
    for _ in range(100):
        clock.stall(0.0002)  # 200 µs of work per tick
        pacer.wait()
        starts.append(clock.now)
    gaps = [b - a for a, b in zip(starts, starts[1:], strict=False)]
    assert max(abs(g - 0.001) for g in gaps) < 1e-5
    assert pacer.late_ticks == 0 and pacer.missed_ticks == 0
    assert clock.slept / 100 == pytest.approx(0.0005, abs=1e-5)  # slept to 300 µs before


def test_a_stall_counts_late_and_missed_ticks_and_does_not_catch_up(clock):
    pacer = Pacer(period=0.001, live=True)
    pacer.wait()
    clock.stall(0.0055)  # a 5.5 ms stall after the tick at t0
    lateness = pacer.wait()  # the tick due at t0 + 1 ms starts at t0 + 5.5 ms
    assert lateness == pytest.approx(0.0045, abs=1e-5)
    assert pacer.late_ticks == 1
    assert pacer.missed_ticks == 4  # the deadlines at t0 + 2 … 5 ms are skipped
    # The following tick keeps to the grid instead of running a burst of catch-up ticks.
    start = clock.now
    assert pacer.wait() == pytest.approx(0.0, abs=1e-5)
    assert clock.now - start == pytest.approx(0.0005, abs=1e-5)


def test_repeated_lateness_is_an_overrun_and_sporadic_lateness_is_not(clock):
    pacer = Pacer(period=0.001, live=True)
    pacer.wait()
    for _ in range(OVERRUN_LATE_TICKS - 1):  # sporadic: spread over more than the window
        clock.stall(0.0016)
        pacer.wait()
        for _ in range(OVERRUN_WINDOW // OVERRUN_LATE_TICKS + 1):
            pacer.wait()
    assert not pacer.overrun and pacer.late_ticks == OVERRUN_LATE_TICKS - 1
    for _ in range(OVERRUN_LATE_TICKS):  # sustained: every tick late
        clock.stall(0.0016)
        pacer.wait()
    assert pacer.overrun


def test_forgetting_the_late_ticks_clears_the_overrun_but_not_the_deadlines(clock):
    pacer = Pacer(period=0.001, live=True)
    pacer.wait()
    for _ in range(OVERRUN_LATE_TICKS):
        clock.stall(0.0016)
        pacer.wait()
    assert pacer.overrun
    pacer.forget_late()  # an explicit reset cleared the latched overrun
    assert not pacer.overrun
    for _ in range(OVERRUN_WINDOW):
        assert pacer.wait() < 0.0005
    assert not pacer.overrun
    assert pacer.late_ticks == OVERRUN_LATE_TICKS  # the counters keep their history
    clock.stall(0.0018)  # a tick and a rebuild in its slack took 1.8 ms: it counts
    assert pacer.wait() > 0.0005 and pacer.late_ticks == OVERRUN_LATE_TICKS + 1
