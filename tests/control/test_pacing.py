import time

from haptwin.control.pacing import OVERRUN_LATE_TICKS, Pacer


def test_batch_never_waits():
    pacer = Pacer(live=False)
    for _ in range(1000):
        assert pacer.wait() == 0.0
    assert pacer.ticks == 1000 and pacer.late_ticks == 0


def test_a_stall_counts_late_and_missed_ticks_and_does_not_catch_up():
    pacer = Pacer(period=0.001, live=True)
    pacer.wait()
    time.sleep(0.0055)  # a 5.5 ms stall: the next tick is late, 4-5 deadlines are gone
    lateness = pacer.wait()
    assert lateness > 0.004
    assert pacer.late_ticks == 1
    assert 4 <= pacer.missed_ticks <= 5
    # The following tick keeps to the grid instead of running a burst of catch-up ticks.
    start = time.perf_counter()
    pacer.wait()
    assert time.perf_counter() - start > 0.0001


def test_repeated_lateness_is_an_overrun():
    pacer = Pacer(period=0.001, live=True)
    pacer.wait()
    for _ in range(OVERRUN_LATE_TICKS):
        time.sleep(0.0016)
        pacer.wait()
    assert pacer.overrun
