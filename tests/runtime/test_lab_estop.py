"""The lab's e-stop: the lab link's count, then the wait for each arm's record to show it."""

import threading

import numpy as np
import pytest

from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, LabLink
from haptwin.control.ipc.layout import FAULT_BITS, bits
from tests.control.test_lab_link import lab_without_processes


class _Process:
    def __init__(self, alive: bool) -> None:
        self.alive = alive

    def is_alive(self) -> bool:
        return self.alive


@pytest.fixture
def link():
    made = LabLink.create()
    yield made
    made.close()


def _record(tick: int, faults: list[str]) -> np.ndarray:
    record = np.zeros(RECORD_WIDTH)
    record[RECORD["tick"]] = tick
    record[RECORD["faults"]] = bits(faults, FAULT_BITS)
    return record


def test_the_estop_returns_when_both_arms_records_show_the_latch(link):
    supervisor = lab_without_processes(link)
    supervisor.processes = {"master": _Process(True), "slave": _Process(True)}
    link.publish("master", _record(40, []))
    link.publish("slave", _record(40, []))
    replies = []
    press = threading.Thread(target=lambda: replies.append(supervisor.estop(timeout=60)))
    press.start()
    while link.estops == 0:  # the word is written first, whatever the records say
        pass
    link.publish("slave", _record(41, ["estop"]))
    assert press.is_alive()  # the master's record does not show it yet
    link.publish("master", _record(42, ["estop", "stale_packet"]))
    press.join(60)
    assert replies[0].ok and replies[0].data == {"not_shown": [], "gone": [], "tick": 42}
    assert link.estops == 1


def test_an_arm_that_does_not_show_the_latch_is_named_and_a_gone_one_not_awaited(link):
    supervisor = lab_without_processes(link)
    supervisor.processes = {"master": _Process(True), "slave": _Process(False)}
    link.publish("master", _record(7, []))
    reply = supervisor.estop(timeout=0.05)
    assert (
        reply.ok and reply.data == {"not_shown": ["master"], "gone": ["slave"]} and link.estops == 1
    )
    link.publish("master", _record(8, ["estop"]))
    reply = supervisor.estop(timeout=60)
    assert reply.data == {"not_shown": [], "gone": ["slave"], "tick": 8} and link.estops == 2
