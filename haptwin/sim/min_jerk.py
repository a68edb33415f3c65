"""Minimum-jerk point-to-point motion, the classic model of a human reach (Flash & Hogan 1985)."""

from __future__ import annotations

import numpy as np


def min_jerk(start: np.ndarray, end: np.ndarray, duration: float, t: float) -> np.ndarray:
    """Position [m], (3,), at time ``t`` [s] of a minimum-jerk move of ``duration`` [s].

    .. math:: x(t) = x_0 + (x_1 - x_0)(10 s^3 - 15 s^4 + 6 s^5), \\quad s = t / T

    Before the move it is ``start``, after it ``end``; velocity and acceleration are zero
    at both ends.
    """
    if duration <= 0.0:
        return np.array(end, dtype=float)
    s = min(max(t / duration, 0.0), 1.0)
    shape = s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
    return start + (end - start) * shape


def min_jerk_duration(distance: float, peak_speed: float, minimum: float = 0.3) -> float:
    """Duration [s] of a minimum-jerk move over ``distance`` [m] peaking at ``peak_speed`` [m/s].

    The profile's peak speed is 1.875 · distance / T.
    """
    return max(minimum, 1.875 * distance / peak_speed)
