"""The robot model's Coriolis and centrifugal torque, added to each command by the driver.

A Franka adds gravity to every torque command, not the Coriolis and centrifugal torque
c(q, q̇) = C(q, q̇) q̇ of the rigid-body dynamics M q̈ + C q̇ + g = τ (paper eq. 2); Franka's
own torque examples add it from the robot's model (``model.coriolis(state)``), and so
does haptwin's driver wherever the library's model gives it. Every law of haptwin (the
coupling, the start-up's PD, the damped stop) then acts on an arm whose velocity-product
torques the robot's own model cancels.

Sent: ``τ_sent = τ + c``, clamped and rate-limited once more from the robot's ``tau_J_d``
(the total it last received), as libfranka's examples do after adding ``coriolis``: the
safety stage bounded haptwin's τ, and the sum must obey the robot's limits too.

Reported: ``tau_J_d`` is the total the robot last received; the driver reports the
haptwin part of it (the τ that total was sent for, looked up among the last commands),
so that the safety stage's rate limit and the watch's lost-command check compare
haptwin's commands with haptwin's commands.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from haptwin.control.finite import all_finite
from haptwin.control.laws.compiled import kernels
from haptwin.control.limits import TorqueLimits, clamp_and_rate_limit

#: Commands remembered for the ``tau_J_d`` lookup: more than the 20 lost in a row after
#: which the robot stops.
_KEPT = 32
#: |tau_J_d − total sent| [N·m] within which the robot's report is that command (it
#: reports single precision).
_SAME_NM = 1e-4


class CoriolisFeed:
    """Adds c(q, q̇) to one arm's commands and maps the robot's ``tau_J_d`` back.

    Args:
        limits: the robot's torque and rate limits.
        dt: the control period [s].
    """

    def __init__(self, limits: TorqueLimits | None = None, dt: float = 0.001) -> None:
        kernels()  # loaded before any tick (``control.laws.compiled``)
        limits = limits or TorqueLimits()
        self._tau_max = limits.tau_max_array
        self._tau_min = limits.tau_min_array
        self._step = limits.safe_step(dt)
        self._sent: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=_KEPT)
        self._received = np.zeros(7)
        #: The Coriolis torque [N·m], (7,), of the latest state (zero until one is given).
        self.coriolis = np.zeros(7)

    def observe(self, coriolis: object, tau_J_d: np.ndarray) -> np.ndarray:
        """Take the robot model's c [N·m] for a new state and return that state's
        ``tau_J_d`` in haptwin's terms (the τ the received total was sent for)."""
        c = np.asarray(coriolis, dtype=float).reshape(-1)
        self.coriolis = c if c.shape == (7,) and all_finite(c) else np.zeros(7)
        self._received = np.asarray(tau_J_d, dtype=float)
        for ours, total in reversed(self._sent):
            if np.max(np.abs(total - self._received)) <= _SAME_NM:
                return ours.copy()
        # Not one of ours (before the first command, or older than those kept): the
        # received total less this state's Coriolis torque.
        return self._received - self.coriolis

    def command(self, tau: np.ndarray) -> np.ndarray:
        """The total [N·m], (7,), to send for haptwin's ``tau``: τ + c within the limits
        and within the rate bound of what the robot last received."""
        reference = self._received
        if reference.shape != (7,) or not all_finite(reference):
            reference = np.zeros(7)
        reference = np.minimum(np.maximum(reference, self._tau_min), self._tau_max)
        total = clamp_and_rate_limit(
            np.asarray(tau, dtype=float) + self.coriolis,
            reference,
            self._tau_max,
            self._step,
            self._tau_min,
        )
        self._sent.append((np.array(tau, dtype=float), total.copy()))
        return total

    def reset(self) -> None:
        """Forget the commands sent (a new control run starts from zero)."""
        self._sent.clear()
        self._received = np.zeros(7)
        self.coriolis = np.zeros(7)
