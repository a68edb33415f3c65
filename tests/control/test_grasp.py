"""The Franka Hand's grasp check (``drivers.grasp``) against a scripted hand."""

import threading
import time

import pytest

from haptwin.control.drivers.errors import DriverError
from haptwin.control.drivers.grasp import GripperReading, GripperWatch, grasp_problem


class Hand:
    """libfranka's ``Gripper.read_once``: the scripted width [m] and grasp; blocks while
    ``hold`` is clear, as the real call waits for the hand's next state."""

    def __init__(self, width: float = 0.02, grasped: bool = True) -> None:
        self.width, self.grasped = width, grasped
        self.hold = threading.Event()
        self.hold.set()
        self.reads = 0

    def read_once(self):
        self.hold.wait(10.0)
        self.reads += 1
        if self.width is None:
            raise RuntimeError("libfranka gripper: UDP receive: Timeout")
        return type("GripperState", (), {"width": self.width, "is_grasped": self.grasped})()


def test_a_hand_holding_nothing_refuses_the_start_and_says_what_to_do():
    with pytest.raises(DriverError, match="no longer grasps the peg.*grasp it"):
        GripperWatch("slave", Hand(grasped=False).read_once).check_now()
    with pytest.raises(DriverError, match="closed to 1.0 mm.*holds nothing"):
        GripperWatch("slave", Hand(width=0.001).read_once).check_now()
    with pytest.raises(DriverError, match="could not be read: libfranka gripper: UDP"):
        GripperWatch("slave", Hand(width=None).read_once).check_now()
    assert GripperWatch("slave", Hand().read_once).check_now().width == 0.02


def test_grasp_lost_is_seen_from_the_thread_s_latest_reading_without_waiting():
    hand = Hand()
    watch = GripperWatch("slave", hand.read_once, period_s=0.001, stale_s=0.5)
    watch.check_now()
    watch.start()
    try:
        now = watch.latest.time
        assert watch.lost(now) == ""
        hand.grasped = False
        reads = hand.reads
        deadline = time.monotonic() + 10
        while watch.lost(time.monotonic()) == "" and time.monotonic() < deadline:
            time.sleep(0.001)
        assert "no longer grasps the peg" in watch.lost(time.monotonic())
        assert hand.reads > reads  # read by the thread, at its own rate
        # a hand that stops answering: the tick still gets its answer at once
        hand.hold.clear()
        time.sleep(0.01)
        latest = watch.latest
        assert "not answered for 0.6 s" in watch.lost(latest.time + 0.6)
    finally:
        watch.stop()
        hand.hold.set()


def test_grasp_problem_at_its_bounds():
    t = 0.0
    assert grasp_problem(GripperReading(0.002, True, t)) == ""
    assert "below the peg" in grasp_problem(GripperReading(0.0019, True, t))
    assert "no longer grasps" in grasp_problem(GripperReading(0.02, False, t))
    with pytest.raises(ValueError):
        GripperWatch("slave", Hand().read_once, period_s=0.1, stale_s=0.05)
