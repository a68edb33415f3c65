"""An arm process's real-time set-up (``runtime.arm_realtime``) with stand-in system calls."""

import pytest

from haptwin.control.drivers.errors import DriverError
from haptwin.runtime.arm_realtime import FIFO_PRIORITY, prepare_realtime


class Calls:
    """Stand-ins for sched_setaffinity, SCHED_FIFO and mlockall, recording their use."""

    def __init__(self, fifo: bool = True, lock: bool = True, cpus: set[int] = frozenset({0, 1})):
        self.granted = {"fifo": fifo, "lock": lock}
        self.cpus = cpus
        self.pinned: list[set[int]] = []
        self.fifo_asked: list[int] = []
        self.locks = 0

    def pin(self, pid: int, cpus: set[int]) -> None:
        if not cpus <= self.cpus:
            raise OSError(22, "Invalid argument")
        self.pinned.append(cpus)

    def fifo(self, priority: int) -> bool:
        self.fifo_asked.append(priority)
        return self.granted["fifo"]

    def lock(self) -> bool:
        self.locks += 1
        return self.granted["lock"]


def run(calls: Calls, cpu, allow_no_rt: bool, want_fifo: bool = True):
    return prepare_realtime(
        "slave", cpu, allow_no_rt, want_fifo, pin=calls.pin, fifo=calls.fifo, lock=calls.lock
    )


def test_enforced_real_time_pins_raises_and_locks():
    calls = Calls()
    got = run(calls, 1, allow_no_rt=False)
    assert got == {"cpu": 1, "realtime_priority": True, "memory_locked": True}
    assert calls.pinned == [{1}] and calls.fifo_asked == [FIFO_PRIORITY] and calls.locks == 1


def test_enforced_real_time_refuses_naming_each_part_that_failed():
    with pytest.raises(DriverError) as err:
        run(Calls(fifo=False, lock=False), None, allow_no_rt=False)
    text = str(err.value)
    assert "SCHED_FIFO priority 80 was refused" in text and "rtprio 99" in text
    assert "mlockall was refused" in text and "memlock unlimited" in text
    assert "--allow-no-rt" in text
    # SCHED_FIFO is required even where the process configuration does not ask for it
    with pytest.raises(DriverError, match="SCHED_FIFO"):
        run(Calls(fifo=False), None, allow_no_rt=False, want_fifo=False)


def test_allow_no_rt_reports_what_it_did_not_get_and_locks_nothing():
    calls = Calls(fifo=False)
    got = run(calls, None, allow_no_rt=True)
    assert got == {"cpu": None, "realtime_priority": False, "memory_locked": False}
    assert calls.locks == 0
    calls = Calls()
    assert run(calls, None, allow_no_rt=True, want_fifo=False)["realtime_priority"] is False
    assert calls.fifo_asked == []


@pytest.mark.parametrize("allow_no_rt", [False, True])
def test_a_cpu_this_machine_cannot_give_is_refused_either_way(allow_no_rt):
    calls = Calls(cpus={0, 1})
    with pytest.raises(DriverError, match="pins this arm to CPU 5, which this machine"):
        run(calls, 5, allow_no_rt)
    assert calls.fifo_asked == [] and calls.locks == 0  # nothing else was changed
