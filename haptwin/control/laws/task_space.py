"""Joint torques between arms of different kinematics, through their statics (Fig. 4).

The paper couples two identical Pandas joint to joint (eqs. 3–6): joint i of the slave
feels what joint i of the master renders. Between arms of different kinematics (the
paper's Fig. 4, left unbuilt there) joint i means nothing to the other arm, so the
slave's external joint torque is carried over as the wrench at its end effector, the one
quantity both arms share:

    τ_ext,s = J_sᵀ f_ext          (the slave's statics; its inverse, below, gives f_ext)
    τ_m     = J_mᵀ R f_ext        (the master's statics; R: slave base → master base)

with J the end-effector Jacobians in each arm's base-aligned axes (``ArmModel.jacobian``:
rows [linear; angular], a wrench [f; m] at the end effector) and R the rotation of the
calibrated base-to-base transform, applied to force and moment alike (each wrench is
taken at its own arm's end effector, so the translation between the bases does not
enter).

The slave's statics are inverted by damped least squares: f_ext minimises
|J_sᵀ f − τ_ext,s|² + λ² |f|²,

    f_ext = (J_s J_sᵀ + λ² I)⁻¹ J_s τ_ext,s,

with λ = 0 away from singularities and, once the smallest singular value σ of J_s falls
under ε, λ² = (1 − (σ/ε)²) λ_max² (Nakamura & Hanafusa, "Inverse kinematic solutions
with singularity robustness for robot manipulator control", J. Dyn. Syst. Meas. Control
108(3), 1986; the damping schedule as reviewed by Chiaverini, Siciliano & Egeland, IEEE
T-CST 2(2), 1994). Away from singularities a torque that is a wrench through J_sᵀ comes
back exactly; the part of τ_ext,s that no end-effector wrench makes (a push on an elbow,
the gravity model's errors in the slave's null space) is left out, since the master's
end effector cannot show it.
"""

from __future__ import annotations

import numpy as np

#: ε: the smallest singular value of J_s [m or 1] under which the inverse is damped.
SINGULAR_EPSILON = 0.04
#: λ_max: the damping at a singularity itself.
DAMPING_MAX = 0.1


def damping_squared(
    sigma_min: float, epsilon: float = SINGULAR_EPSILON, damping_max: float = DAMPING_MAX
) -> float:
    """λ² for a Jacobian whose smallest singular value is ``sigma_min``: 0 from ε up,
    rising to λ_max² at σ = 0 (module docstring)."""
    if sigma_min >= epsilon:
        return 0.0
    ratio = sigma_min / epsilon
    return (1.0 - ratio * ratio) * damping_max * damping_max


def wrench_from_joint_torque(
    jacobian: np.ndarray,
    tau: np.ndarray,
    epsilon: float = SINGULAR_EPSILON,
    damping_max: float = DAMPING_MAX,
) -> np.ndarray:
    """The end-effector wrench [f; m] (6,) [N, N·m] whose statics best give the joint
    torques ``tau`` (n,) [N·m] through ``jacobian`` (6, n): damped least squares
    (module docstring). A new array."""
    jac = np.asarray(jacobian, dtype=float)
    sigma_min = float(np.linalg.svd(jac, compute_uv=False)[-1])
    normal = jac @ jac.T
    lam2 = damping_squared(sigma_min, epsilon, damping_max)
    if lam2 > 0.0:
        normal = normal + lam2 * np.eye(6)
    return np.linalg.solve(normal, jac @ np.asarray(tau, dtype=float))


def rotate_wrench(rotation: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """``wrench`` [f; m] (6,) in another frame's axes: force and moment each rotated by
    ``rotation`` (3, 3)."""
    wrench = np.asarray(wrench, dtype=float)
    return np.concatenate([rotation @ wrench[:3], rotation @ wrench[3:]])


def mapped_torque(
    slave_jacobian: np.ndarray,
    tau_ext_slave: np.ndarray,
    master_jacobian: np.ndarray,
    rotation: np.ndarray | None = None,
) -> np.ndarray:
    """The master's joint torques [N·m] (n_m,) that put on its end effector the wrench the
    slave's external torques ``tau_ext_slave`` (n_s,) show at the slave's (Fig. 4):
    J_mᵀ R f_ext with f_ext from ``wrench_from_joint_torque``; ``rotation`` R (3, 3),
    slave base → master base (``None``: the same axes)."""
    wrench = wrench_from_joint_torque(slave_jacobian, tau_ext_slave)
    if rotation is not None:
        wrench = rotate_wrench(rotation, wrench)
    return np.asarray(master_jacobian, dtype=float).T @ wrench
