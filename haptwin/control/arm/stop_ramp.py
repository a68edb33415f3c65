"""How long a process's damped-stop ramp lasts before it exits: until the arms are at rest.

Every way a loop process ends (a shutdown, a signal, a lost console) latches the e-stop:
each arm's command ramps, rate limited, to the damped stop τ = −D·q̇
(``control.arm.safety``). The process then ticks on for at least ``STOP_TICKS`` ticks and
after that until every joint of every arm it drives is slower than ``REST_SPEED``, or
for at most ``REST_WAIT_TICKS`` more ticks; either way ``StopRamp`` says how it ended
(``outcome``, ``words``), and the process writes that to its telemetry ring
(``TelemetryRing.report_ramp``) for its supervisor to report.

No I/O: the loop hands in the tick and the arms' joint speeds.
"""

from __future__ import annotations

import numpy as np

#: Ticks the arms get to ramp down to the damped stop before the process may exit.
STOP_TICKS = 200
#: Every joint slower than this [rad/s]: the arm is at rest.
REST_SPEED = 0.01
#: Ticks after ``STOP_TICKS`` the process waits at most for the arms to come to rest
#: (2 s at 1 kHz: a damped arm slows by e in well under a second; a supervisor gives a
#: stopping process 5 s).
REST_WAIT_TICKS = 2000
#: ``outcome`` codes.
RUNNING, AT_REST, NOT_AT_REST = 0, 1, 2


class StopRamp:
    """The damped-stop ramp of a process that ends, from the tick its e-stop latched.

    Args:
        start: the tick at which the ramp began.
    """

    def __init__(self, start: int) -> None:
        self.start = start
        self.outcome = RUNNING
        #: The fastest joint [rad/s] at the ramp's end (or now).
        self.speed = float("inf")
        self.ticks = 0

    def done(self, tick: int, *speeds: np.ndarray) -> bool:
        """True when the process may exit at ``tick``: ``STOP_TICKS`` have passed and
        every joint in ``speeds`` (each arm's q̇ [rad/s]) is below ``REST_SPEED``, or
        ``REST_WAIT_TICKS`` more have."""
        self.ticks = tick - self.start
        if self.ticks < STOP_TICKS:
            return False
        self.speed = max(float(np.max(np.abs(dq))) for dq in speeds)
        if self.speed < REST_SPEED:
            self.outcome = AT_REST
        elif self.ticks >= STOP_TICKS + REST_WAIT_TICKS:
            self.outcome = NOT_AT_REST
        return self.outcome != RUNNING


def ramp_words(outcome: int, ticks: int, speed: float) -> str:
    """How a ramp ended, in words (``""`` while it runs)."""
    if outcome == AT_REST:
        return (
            f"the arms came to rest in the damped stop after {ticks} ticks "
            f"(fastest joint {speed:.4f} rad/s, below {REST_SPEED})"
        )
    if outcome == NOT_AT_REST:
        return (
            f"the arms were still moving when the damped-stop ramp ended after {ticks} "
            f"ticks: fastest joint {speed:.4f} rad/s (rest is below {REST_SPEED})"
        )
    return ""
