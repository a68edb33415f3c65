"""The continuous cubic squash of small torques (§IV-E, eq. 6)."""

from __future__ import annotations

import numpy as np

#: Up to this many values, the squash runs over plain floats: for one arm's seven
#: torques numpy's per-call cost exceeds the arithmetic (same IEEE operations either
#: way, so both paths agree bit for bit).
_FLOAT_PATH_MAX = 16


def squash(tau: np.ndarray, threshold: float = 1.0) -> np.ndarray:
    """Suppress torques under ``threshold`` [N·m] without a jump; keep the rest (eq. 6).

    .. math::

        \\tau_{sq} = \\begin{cases} \\theta (\\tau_m / \\theta)^3 & |\\tau_m| < \\theta \\\\
                                   \\tau_m & \\text{otherwise} \\end{cases}

    With the paper's θ = 1 N·m this is exactly eq. 6 (τ³ inside ±1). The output is
    continuous at ±θ, so a torque crossing the threshold causes no jerk. θ = 0 passes
    everything through. Returns a new array of ``tau``'s shape.
    """
    tau = np.asarray(tau, dtype=float)
    if threshold <= 0.0:
        return tau.copy()
    if tau.ndim == 1 and tau.size <= _FLOAT_PATH_MAX:
        th = float(threshold)
        return np.array(
            [
                th * ((t / th) * (t / th) * (t / th)) if abs(t / th) < 1.0 else t
                for t in tau.tolist()
            ]
        )
    scaled = tau / threshold
    return np.where(np.abs(scaled) < 1.0, threshold * (scaled * scaled * scaled), tau)
