"""Damped least-squares inverse kinematics on an ``ArmModel`` (set-up, scripts; not per tick)."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from haptwin.control.model import ArmModel
from haptwin.errors import HaptwinError


class IKDidNotConverge(HaptwinError):
    """The solver stopped before reaching the target; carries the best configuration found."""

    def __init__(self, q: np.ndarray, error: float) -> None:
        self.q = q
        self.error = error
        super().__init__(f"inverse kinematics stopped at error {error:.2e}")


@functools.lru_cache(maxsize=8)
def _identity(n: int, scale: float = 1.0) -> np.ndarray:
    """``scale · I_n``, read-only, made once per (n, scale)."""
    out = scale * np.eye(n)
    out.setflags(write=False)
    return out


def ik_step(
    model: ArmModel,
    q: np.ndarray,
    target: pin.SE3,
    damping: float = 1e-6,
    posture: np.ndarray | None = None,
    posture_gain: float = 0.1,
) -> tuple[np.ndarray, float, float]:
    """One damped least-squares step toward ``target``.

    ``dq = −J⁺ e`` with ``e = log(T_ee⁻¹ T_target)`` and ``J⁺ = Jᵀ (J Jᵀ + λ I)⁻¹``;
    with ``posture`` [rad], (7,), plus ``posture_gain · (posture − q)`` projected into
    the Jacobian's null space. Returns (new q clipped to the joint limits, squared
    error before the step, largest null-space step).
    """
    m, d = model.model, model.data
    pin.forwardKinematics(m, d, q)
    offset = pin.updateFramePlacement(m, d, model.ee_frame_id).actInv(target)
    error = pin.log6(offset).vector
    jac = pin.computeFrameJacobian(m, d, q, model.ee_frame_id, pin.ReferenceFrame.LOCAL)
    jac = -pin.Jlog6(offset) @ jac
    pinv = jac.T @ np.linalg.inv(jac @ jac.T + _identity(6, damping))
    step = -pinv @ error
    null_step = 0.0
    if posture is not None:
        null = (_identity(model.dof) - pinv @ jac) @ (posture_gain * (posture - q))
        null_step = float(np.abs(null).max())
        step += null
    # np.clip's minimum(maximum(x, lower), upper), without its wrapper's cost.
    q_next = np.minimum(np.maximum(q + step, model.q_lower), model.q_upper)
    return q_next, float(error @ error), null_step


def solve_ik(
    model: ArmModel,
    position: np.ndarray,
    rotation: np.ndarray,
    q0: np.ndarray,
    tol: float = 1e-9,
    max_iters: int = 500,
    damping: float = 1e-6,
    posture: np.ndarray | None = None,
    posture_gain: float = 0.1,
) -> np.ndarray:
    """Joint angles [rad], (7,), placing the end effector at ``position`` [m], ``rotation``.

    Repeats ``ik_step`` until the squared 6D error is below ``tol`` (and, with a
    ``posture``, the redundant degree of freedom has settled near it, e.g. away from
    the shoulder singularity). Raises ``IKDidNotConverge`` if the error stays above
    ``tol``.
    """
    target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))
    q = np.array(q0, dtype=float)
    err = np.inf
    for _ in range(max_iters):
        q_next, err, null_step = ik_step(model, q, target, damping, posture, posture_gain)
        if err < tol and (posture is None or null_step < 1e-6):
            return q
        q = q_next
    if err < tol:  # on target; the posture only approached
        return q
    raise IKDidNotConverge(q, err)
