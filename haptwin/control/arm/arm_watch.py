"""The per-tick watch on a real arm: robot mode, errors, lost commands, success rate.

libfranka reports, with each state, the robot's mode, its current errors, the command
it last received (``tau_J_d``) and the share of our last 100 commands that arrived in
time (``control_command_success_rate``). While an arm is under our torque control,
anything but mode ``Move`` without errors means the robot no longer does what we
command (a reflex, the user stop, hand guiding).

Lost commands are seen directly in the ``tau_J_d`` each state reports: a new command
of ours has arrived when it shows the command sent last, or newly shows the one sent
before (a command that arrived one state late, which happens when the robot's next
state left before our answer; against franky-sim 1.4% of states here, and nearly all
of them when the machine is loaded). The robot stops after 20 lost commands in a row;
the watch latches once no new command of ours has arrived for ``LOST_S`` of the
robot's clock (15 ms), before the robot gives up on its own. A
success rate below the configured minimum for ``success_rate_ticks`` ticks in a row is
the slower sign of a failing link. Either latches ``arm_fault``: that arm stops, and
the other one stops because it sees the fault.
"""

from __future__ import annotations

import numpy as np

from haptwin.control.arm.arm_state import ArmMode, ArmState

#: Longest time [s] on the robot's clock without a confirmed command: 15 robot ticks,
#: three quarters of the 20 lost commands in a row after which the robot stops.
LOST_S = 0.015
#: |tau_J_d − sent| [N·m] within which a command counts as received: the robot reports
#: tau_J_d in single precision (about 5e-6 N·m at 87 N·m).
ECHO_TOLERANCE_NM = 1e-4


class ArmWatch:
    """Checks each state of one arm under torque control.

    Args:
        min_success_rate: lowest acceptable ``command_success_rate`` (0-1].
        success_rate_ticks: ticks in a row below it that count as a fault.
        lost_s: longest time [s] on the robot's clock without a confirmed command.
    """

    def __init__(
        self, min_success_rate: float, success_rate_ticks: int, lost_s: float = LOST_S
    ) -> None:
        self.min_success_rate = min_success_rate
        self.success_rate_ticks = success_rate_ticks
        self.lost_s = lost_s
        self._low = 0
        #: Robot time [s] since the robot last confirmed the command sent before.
        self.unconfirmed_s = 0.0
        #: The lowest success rate seen since start (or the last ``reset``).
        self.lowest_success_rate = 1.0
        #: States that confirmed no new command since start or reset.
        self.lost = 0
        self._before: np.ndarray | None = None
        self._last_echo: np.ndarray | None = None
        #: Why the last fault was raised, empty before any.
        self.reason = ""

    def check(
        self, state: ArmState, sent: np.ndarray | None = None, elapsed: float = 0.001
    ) -> bool:
        """True when ``state`` is a fault (``reason`` says why).

        Args:
            state: the arm's state.
            sent: the command sent after the previous state [N·m], (7,), ``None`` when
                none was (or the robot does not report what it received).
            elapsed: robot time [s] since the previous state.
        """
        rate = state.command_success_rate
        self.lowest_success_rate = min(self.lowest_success_rate, rate)
        self._low = self._low + 1 if rate < self.min_success_rate else 0
        if sent is not None:
            echo = state.tau_J_d
            late = (
                self._before is not None
                and _same(echo, self._before)
                and (self._last_echo is None or not _same(self._last_echo, self._before))
            )
            if _same(echo, sent) or late:
                self.unconfirmed_s = 0.0
            else:
                self.unconfirmed_s += elapsed
                self.lost += 1
            self._last_echo = echo
        self._before = sent
        if state.errors:
            self.reason = "robot errors: " + ", ".join(state.errors)
        elif state.mode is not ArmMode.MOVE:
            self.reason = f"robot mode {state.mode.value} under torque control"
        elif self.unconfirmed_s >= self.lost_s - 1e-9:
            self.reason = (
                f"the robot received no new command of haptwin's for "
                f"{self.unconfirmed_s * 1000:.0f} ms of its clock (its tau_J_d shows none of "
                "the last ones sent; it stops itself after 20 lost commands)"
            )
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
        self.unconfirmed_s = 0.0
        self.lost = 0
        self._before = None
        self._last_echo = None
        self.lowest_success_rate = 1.0
        self.reason = ""


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """``a`` and ``b`` [N·m], (7,), are one command (within ``ECHO_TOLERANCE_NM``)."""
    return bool(np.max(np.abs(a - b)) <= ECHO_TOLERANCE_NM)
