"""The console's heartbeat as a loop judges it: ``server_lost``, after a start-up grace.

A loop (``runtime.process`` for the simulation, ``runtime.arm_process`` for a real arm)
looks at the age of the console's last heartbeat every 100 ticks. A heartbeat older than
``timeout_s`` means the console is gone: the loop latches ``server_lost`` and ends its
process through the damped-stop ramp. During the first ``grace_s`` of the loop the
console is still starting (importing, loading meshes, opening its ports) and, on a busy
machine, its heartbeat thread can wait seconds for the interpreter; a late heartbeat
then is counted (``late``, ``worst_age_s``) for the console to report, not a fault. A
console that never beats at all is still lost once the grace has passed.

No I/O: the loop hands in the age and its clock.
"""

from __future__ import annotations

import math

#: Seconds from the loop's first tick in which a late console heartbeat is reported,
#: not latched (``ProcessConfig.startup_grace_s``'s default).
STARTUP_GRACE_S = 10.0


class ConsoleWatch:
    """Whether the console is lost, from its heartbeat's age.

    Args:
        timeout_s: heartbeat age [s] that counts as a lost console.
        grace_s: seconds after ``started`` in which a late heartbeat is only counted.
        started: the loop's clock [s] at its first tick.
    """

    def __init__(self, timeout_s: float, grace_s: float, started: float) -> None:
        self.timeout_s = timeout_s
        self.grace_end = started + grace_s
        #: Checks during the grace at which the heartbeat was late.
        self.late = 0
        #: The oldest heartbeat age [s] seen late during the grace (finite ages only).
        self.worst_age_s = 0.0

    def lost(self, age: float, now: float) -> bool:
        """True when the heartbeat of age ``age`` [s] at ``now`` means the console is
        lost; during the grace a late one is counted instead."""
        if not age > self.timeout_s:
            return False
        if now < self.grace_end:
            self.late += 1
            if math.isfinite(age):
                self.worst_age_s = max(self.worst_age_s, age)
            return False
        return True
