"""The continuous cubic squash of small torques (§IV-E, eq. 6)."""

from __future__ import annotations

import numpy as np


def squash(tau: np.ndarray, threshold: float = 1.0) -> np.ndarray:
    """Suppress torques under ``threshold`` [N·m] without a jump; keep the rest (eq. 6).

    .. math::

        \\tau_{sq} = \\begin{cases} \\theta (\\tau_m / \\theta)^3 & |\\tau_m| < \\theta \\\\
                                   \\tau_m & \\text{otherwise} \\end{cases}

    With the paper's θ = 1 N·m this is exactly eq. 6 (τ³ inside ±1). The output is
    continuous at ±θ, so a torque crossing the threshold causes no jerk. θ = 0 passes
    everything through.
    """
    tau = np.asarray(tau, dtype=float)
    if threshold <= 0.0:
        return tau.copy()
    scaled = tau / threshold
    return np.where(np.abs(scaled) < 1.0, threshold * (scaled * scaled * scaled), tau)
