"""Joint torque coupling: the master's real channel from the slave's torques (§IV-D/E)."""

from __future__ import annotations

import numpy as np

from haptwin.control.laws.squash import squash


def torque_coupling_torque(
    tau_ext_filtered: np.ndarray, k_tau: np.ndarray, threshold: float
) -> np.ndarray:
    """Master real-channel torque [N·m], (7,), from the slave's filtered external torque.

    .. math::

        \\tau_{m} = -k_\\tau \\circ \\mathrm{sq}\\big(\\mathrm{KF}(\\tau_s - g(q_s))\\big)

    ``tau_ext_filtered`` is the slave's measured joint torque minus its gravity, through
    the Kalman filter of eqs. 4-5 (``TorqueKalmanFilter``); it is squashed by eq. 6 and
    scaled by k_τ (§IV-D). The sign makes the master resist what resists the slave: a
    slave pushing against an obstacle measures the torque its PD spends toward the
    master, and the master receives that torque reversed, pushing the operator back.

    Args:
        tau_ext_filtered: [N·m], (7,). k_tau: scale per joint, (7,).
        threshold: squash threshold θ [N·m] (1 in the paper).
    """
    out = squash(tau_ext_filtered, threshold)
    out *= k_tau
    return np.negative(out, out=out)
