"""Minimum-jerk point-to-point motion (Flash & Hogan 1985): the classic model of a human
reach, and the profile of the arms' start-up moves.

.. math:: s(\\tau) = 10\\tau^3 - 15\\tau^4 + 6\\tau^5, \\quad \\tau = t / T \\in [0, 1]

Velocity and acceleration are zero at both ends; the peak speed, at τ = 1/2, is
``MIN_JERK_PEAK`` = 15/8 times the mean.
"""

from __future__ import annotations

import numpy as np

#: Peak over mean speed of the profile, ds/dτ at τ = 1/2.
MIN_JERK_PEAK = 1.875


def min_jerk_progress(tau: float) -> tuple[float, float]:
    """(s, ds/dτ) of the profile at the normalised time ``tau`` (clamped to [0, 1])."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    return s, 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)


def min_jerk(start: np.ndarray, end: np.ndarray, duration: float, t: float) -> np.ndarray:
    """Position [m], (3,), at time ``t`` [s] of a minimum-jerk move of ``duration`` [s].

    .. math:: x(t) = x_0 + (x_1 - x_0)\\, s(t / T)

    Before the move it is ``start``, after it ``end``.
    """
    if duration <= 0.0:
        return np.array(end, dtype=float)
    return start + (end - start) * min_jerk_progress(t / duration)[0]


def min_jerk_duration(distance: float, peak_speed: float, minimum: float = 0.3) -> float:
    """Duration [s] of a minimum-jerk move over ``distance`` [m] peaking at ``peak_speed`` [m/s].

    The profile's peak speed is ``MIN_JERK_PEAK`` · distance / T.
    """
    return max(minimum, MIN_JERK_PEAK * distance / peak_speed)
