"""The per-tick watch on a real arm: robot mode, errors and command success rate.

libfranka reports, with each state, the robot's mode, its current errors and the share
of our last 100 commands that arrived in time (``control_command_success_rate``). While
an arm is under our torque control, anything but mode ``Move`` without errors means the
robot no longer does what we command (a reflex, the user stop, hand guiding); a success
rate below the configured minimum for ``success_rate_ticks`` ticks in a row means the
link to the robot is failing before libfranka itself gives up. Either latches
``arm_fault``: that arm stops, and the other one stops because it sees the fault.
"""

from __future__ import annotations

from haptwin.control.arm_state import ArmMode, ArmState


class ArmWatch:
    """Checks each state of one arm under torque control.

    Args:
        min_success_rate: lowest acceptable ``command_success_rate`` (0-1].
        success_rate_ticks: ticks in a row below it that count as a fault.
    """

    def __init__(self, min_success_rate: float, success_rate_ticks: int) -> None:
        self.min_success_rate = min_success_rate
        self.success_rate_ticks = success_rate_ticks
        self._low = 0
        #: The lowest success rate seen since start (or the last ``reset``).
        self.lowest_success_rate = 1.0
        #: Why the last fault was raised, empty before any.
        self.reason = ""

    def check(self, state: ArmState) -> bool:
        """True when ``state`` is a fault (``reason`` says why)."""
        rate = state.command_success_rate
        self.lowest_success_rate = min(self.lowest_success_rate, rate)
        self._low = self._low + 1 if rate < self.min_success_rate else 0
        if state.errors:
            self.reason = "robot errors: " + ", ".join(state.errors)
        elif state.mode is not ArmMode.MOVE:
            self.reason = f"robot mode {state.mode.value} under torque control"
        elif self._low >= self.success_rate_ticks:
            self.reason = (
                f"command success rate {rate:.2f} below {self.min_success_rate:.2f} "
                f"for {self._low} ticks"
            )
        else:
            return False
        return True

    def reset(self) -> None:
        """Forget the history (after an operator's recovery)."""
        self._low = 0
        self.lowest_success_rate = 1.0
        self.reason = ""
