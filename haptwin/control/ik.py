"""Damped least-squares inverse kinematics on an ``ArmModel`` (set-up, scripts; not per tick)."""

from __future__ import annotations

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

    Iterates ``dq = Jᵀ (J Jᵀ + λ I)⁻¹ e`` with the 6D error ``e = log(T_ee⁻¹ T_target)``
    expressed in the end-effector frame, clipping to the joint limits. With ``posture``
    [rad], (7,), each step also moves by ``posture_gain · (posture − q)`` projected into
    the Jacobian's null space, so the redundant degree of freedom settles near that
    posture (e.g. away from the shoulder singularity). Raises ``IKDidNotConverge`` if
    the squared error stays above ``tol``.
    """
    target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))
    q = np.array(q0, dtype=float)
    m, d = model.model, model.data
    err = np.inf
    settled = posture is None
    for _ in range(max_iters):
        pin.framesForwardKinematics(m, d, q)
        error = pin.log6(d.oMf[model.ee_frame_id].actInv(target)).vector
        err = float(error @ error)
        if err < tol and (posture is None or settled):
            return q
        jac = pin.computeFrameJacobian(m, d, q, model.ee_frame_id, pin.ReferenceFrame.LOCAL)
        jac = -pin.Jlog6(d.oMf[model.ee_frame_id].actInv(target)) @ jac
        pinv = jac.T @ np.linalg.inv(jac @ jac.T + damping * np.eye(6))
        step = -pinv @ error
        if posture is not None:
            null = (np.eye(model.dof) - pinv @ jac) @ (posture_gain * (posture - q))
            settled = float(np.abs(null).max()) < 1e-6
            step += null
        q = np.clip(q + step, model.q_lower, model.q_upper)
    if err < tol:  # on target; the posture only approached
        return q
    raise IKDidNotConverge(q, err)
