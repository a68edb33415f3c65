"""The Franka Hand's grasp on the peg: checked before start-up and on every tick.

Where the lab file says a hand is fitted (``[slave] hand = true``), the peg is held by
it, and a dropped peg would otherwise run the whole trial. ``GripperWatch`` reads the
hand's state (libfranka's ``Gripper::readOnce``: ``width`` [m], ``is_grasped``) in a
thread of its own, at the hand's own rate, and keeps the latest reading as one
immutable object; the arm's tick takes it by a plain attribute read, never waiting on
a lock or on the hand (``lost``). Before start-up ``check_now`` reads once and refuses
a hand that holds nothing.

A grasp counts as lost when ``is_grasped`` is false, the fingers have closed past
``min_width`` (nothing between them), the hand stopped answering for ``stale_s``, or
its reads raise (libfranka's words are kept). The arm then latches ``grasp_lost``, and
the master's trial, which sees it in the slave's record, aborts with it; the rows so
far stay recorded, as for every aborted trial.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from haptwin.control.drivers.errors import DriverError

#: Narrowest opening [m] of fingers that still hold the peg: below it they closed on air.
MIN_WIDTH_M = 0.002
#: Longest time [s] without a reading of the hand before its grasp counts as lost.
STALE_S = 0.5
#: Period [s] between the thread's reads (the hand itself answers at about 20-50 Hz).
PERIOD_S = 0.02


@dataclass(frozen=True)
class GripperReading:
    """One reading of the hand: ``width`` [m], ``is_grasped``, ``time`` [s] on
    ``time.monotonic``; ``error``: libfranka's words when the read raised."""

    width: float
    is_grasped: bool
    time: float
    error: str = ""


def grasp_problem(reading: GripperReading, min_width: float = MIN_WIDTH_M) -> str:
    """Why ``reading`` is no grasp on the peg, or ``""`` while it holds."""
    if reading.error:
        return f"the Franka Hand's state could not be read: {reading.error}"
    if not reading.is_grasped:
        return f"the Franka Hand no longer grasps the peg (width {reading.width * 1000:.1f} mm)"
    if reading.width < min_width:
        return (
            f"the Franka Hand closed to {reading.width * 1000:.1f} mm, below the peg's "
            f"{min_width * 1000:.1f} mm: it holds nothing"
        )
    return ""


class GripperWatch:
    """The hand of arm ``name``, read in a thread; ``lost`` for the tick.

    Args:
        name: the arm (``"slave"``).
        read_once: reads the hand once (libfranka's ``Gripper.read_once``), returning an
            object with ``width`` [m] and ``is_grasped``; may block until the hand answers.
        period_s: pause [s] between reads.
        stale_s: longest age [s] of the latest reading before the grasp counts as lost.
        min_width: narrowest width [m] that still holds the peg.
    """

    def __init__(
        self,
        name: str,
        read_once: Callable[[], Any],
        period_s: float = PERIOD_S,
        stale_s: float = STALE_S,
        min_width: float = MIN_WIDTH_M,
    ) -> None:
        if not (period_s > 0 and stale_s > period_s and min_width >= 0):
            raise ValueError("need period_s > 0, stale_s > period_s and min_width >= 0")
        self.name = name
        self._read_once = read_once
        self.period_s = period_s
        self.stale_s = stale_s
        self.min_width = min_width
        #: The latest reading, replaced whole by the thread (a reference swap: no lock).
        self.latest: GripperReading | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _read(self) -> GripperReading:
        try:
            state = self._read_once()
            return GripperReading(float(state.width), bool(state.is_grasped), time.monotonic())
        except Exception as exc:  # libfranka's GripperException, NetworkException, ...
            return GripperReading(0.0, False, time.monotonic(), str(exc) or type(exc).__name__)

    def check_now(self) -> GripperReading:
        """Read once, before start-up; ``DriverError`` saying what to do when the hand
        holds no peg."""
        reading = self._read()
        self.latest = reading
        problem = grasp_problem(reading, self.min_width)
        if problem:
            raise DriverError(
                f"{self.name}: {problem}. Put the peg between the fingers and grasp it "
                "(Desk, or the hand's grasp command), then start again"
            )
        return reading

    def start(self) -> None:
        """Read in a daemon thread until ``stop``."""
        self._thread = threading.Thread(target=self._run, name="haptwin-gripper", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.latest = self._read()
            self._stop.wait(self.period_s)

    def lost(self, now: float) -> str:
        """Why the grasp is lost as of ``now`` [s] (``time.monotonic``), or ``""``; one
        attribute read, never a wait."""
        reading = self.latest
        if reading is None:
            return "no reading of the Franka Hand yet"
        if now - reading.time > self.stale_s:
            return f"the Franka Hand has not answered for {now - reading.time:.1f} s"
        return grasp_problem(reading, self.min_width)

    def stop(self) -> None:
        """End the thread (it may still be inside one read)."""
        self._stop.set()


def open_hand(name: str, robot: str, address: str) -> GripperWatch:
    """The ``GripperWatch`` of the Franka Hand at ``address`` on a ``robot`` (``"fr3"``:
    pylibfranka's ``Gripper``; ``"panda"``: panda-python's bundled libfranka's)."""
    try:
        if robot == "fr3":
            import pylibfranka

            gripper = pylibfranka.Gripper(address)
        else:
            import panda_py.libfranka

            gripper = panda_py.libfranka.Gripper(address)
    except Exception as exc:
        raise DriverError(
            f"{name}: the lab file says a Franka Hand is fitted, but none answers at "
            f"{address}: {exc}"
        ) from exc
    return GripperWatch(name, gripper.read_once)
