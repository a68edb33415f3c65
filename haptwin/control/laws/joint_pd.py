"""Joint-space PD laws: the slave's tracking of the master (§IV-A) and the master's
joint angle coupling (§IV-C, eq. 3)."""

from __future__ import annotations

import numpy as np


def slave_tracking_torque(
    q_s: np.ndarray,
    dq_s: np.ndarray,
    q_m: np.ndarray,
    dq_m: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
) -> np.ndarray:
    """Slave torque [N·m], (7,), driving its joints to the master's (§IV-A).

    .. math::

        \\tau_s = k_p \\circ (q_m - q_s) + k_d \\circ (\\dot q_m - \\dot q_s)

    The damping acts on the velocity *error*, not on the slave's own velocity: a PD to a
    moving target then follows a master moving at constant speed with no steady lag
    (absolute damping, ``-k_d ∘ q̇_s``, would trail it by ``k_d ∘ q̇ / k_p``), and for a
    master at rest both forms coincide.

    Args:
        q_s, dq_s: slave joint angles [rad] and velocities [rad/s], (7,).
        q_m, dq_m: master joint angles [rad] and velocities [rad/s], (7,).
        kp: [N·m/rad], (7,). kd: [N·m·s/rad], (7,).
    """
    return kp * (q_m - q_s) + kd * (dq_m - dq_s)


def position_coupling_torque(
    q_m: np.ndarray, dq_m: np.ndarray, q_s: np.ndarray, kp: np.ndarray, kd: np.ndarray
) -> np.ndarray:
    """Master real-channel torque [N·m], (7,), of joint angle coupling (§IV-C, eq. 3).

    .. math::

        \\tau_{ext} = k_p \\circ (q_s(t) - q_m(t)) - k_d \\circ \\dot q_m(t)

    Args:
        q_m, dq_m: master joint angles [rad] and velocities [rad/s], (7,).
        q_s: slave joint angles [rad], (7,).
        kp: [N·m/rad], (7,). kd: [N·m·s/rad], (7,).
    """
    return kp * (q_s - q_m) - kd * dq_m
