"""The cap on what the master renders to the person holding it (joint torque, handle force).

Franka's own limits (87/12 N·m per joint, the collision reflex behind them) protect the
robot, not the hand on its handle: a torque-coupling spike or a fixture gain typed in
wrong could push the handle with hundreds of newtons. The master's rendered torque is
therefore scaled down, as a whole (its direction kept), until

- every joint torque is within ``tau_max`` (which also bounds what the elbow does, the
  null-space part that no handle force balances), and
- the force at the handle that the torque needs to be held still, the force part of
  the wrench ``w`` with ``Jᵀ w = τ`` (least squares, eq. 1 read backwards):

  .. math:: w = (J J^\\top + \\lambda^2 I)^{-1} J \\tau, \\qquad
            \\|w_{1:3}\\| \\le f_{max}

  is within ``force_max``.

Defaults: ISO/TS 15066:2016, Annex A, Table A.2 gives 140 N as the largest permissible
quasi-static (clamping) contact force on the hands and fingers, and twice that for a
transient contact. The default ``force_max`` of 40 N is under a third of it: a force a
seated person holds with one hand without effort. The default ``tau_max`` is that
force at the lever arms the joints have to the handle: 20 N·m at the shoulder and elbow
joints (≈ 0.5 m), 5 N·m at the wrist (≈ 0.125 m).

Bounds (a lab file may loosen the cap up to these, never past them): ``force_max`` ≤
``FORCE_MAX_N``, ISO/TS 15066's 140 N quasi-static limit for the hand itself; and each
``tau_max`` ≤ ``TAU_MAX_BOUND``, the default cap's joint torques at that force (the same
lever arms, 3.5 × the default: 70 N·m at the shoulder and elbow, 17.5 N·m at the wrist),
within Franka's own 87/12 N·m (so 12 N·m at the wrist). A cap past them would protect
the robot only, not the hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.laws.compiled import kernels
from haptwin.control.robot_bounds import TAU_MAX as ROBOT_TAU_MAX
from haptwin.errors import ConfigError
from haptwin.ranges import Range

#: Regularisation λ² of (J Jᵀ) [m²]: negligible away from singularities, keeps it invertible.
_REGULARISATION = 1e-9


def _default_tau_max() -> tuple[float, ...]:
    return (20.0, 20.0, 20.0, 20.0, 5.0, 5.0, 5.0)


#: The default ``force_max`` [N], for which ``_default_tau_max`` holds.
DEFAULT_FORCE_N = 40.0
#: ``force_max`` [N]: ISO/TS 15066:2016, Annex A, Table A.2, the largest permissible
#: quasi-static contact force on the hands and fingers.
FORCE_MAX_N = Range(
    0.0, 140.0, low_open=True, unit="N (ISO/TS 15066's quasi-static limit for the hand)"
)
#: Largest ``tau_max`` per joint [N·m], (7,): the default cap's joint torques at 140 N
#: (× 140 / 40), within Franka's joint limits: (70, 70, 70, 70, 12, 12, 12).
TAU_MAX_BOUND = tuple(
    min(t * FORCE_MAX_N.high / DEFAULT_FORCE_N, robot)
    for t, robot in zip(_default_tau_max(), ROBOT_TAU_MAX, strict=True)
)


@dataclass(frozen=True)
class MasterCap:
    """The bounds on the master's rendered torque.

    Attributes:
        tau_max: largest |τ_i| per joint [N·m], (7,).
        force_max: largest force at the handle [N].
    """

    tau_max: tuple[float, ...] = field(default_factory=_default_tau_max)
    force_max: float = DEFAULT_FORCE_N

    def __post_init__(self) -> None:
        tau = np.asarray(self.tau_max, dtype=float)
        bound = np.asarray(TAU_MAX_BOUND)
        if tau.shape != (7,) or not np.all(np.isfinite(tau)) or np.any(tau <= 0):
            raise ConfigError(
                "master_cap.tau_max",
                f"must be 7 positive finite torques in N·m, got {self.tau_max}",
            )
        if np.any(tau > bound):
            j = int(np.argmax(tau > bound))
            raise ConfigError(
                "master_cap.tau_max",
                f"joint {j + 1}'s {tau[j]:g} N·m is over {bound[j]:g} N·m, the default cap "
                f"at ISO/TS 15066's {FORCE_MAX_N.high:g} N for the hand (bounds {TAU_MAX_BOUND})",
            )
        if not (isinstance(self.force_max, int | float) and math.isfinite(self.force_max)):
            raise ConfigError(
                "master_cap.force_max", f"must be a finite number in N, got {self.force_max!r}"
            )
        if self.force_max not in FORCE_MAX_N:
            raise ConfigError(
                "master_cap.force_max",
                f"must lie in {FORCE_MAX_N}, got {self.force_max!r}",
            )


def handle_force(tau: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """The force [N], (3,), at the handle that holds joint torques ``tau`` [N·m], (7,),
    still: the force part of the least-squares wrench with ``Jᵀ w = τ``.

    Args:
        tau: joint torques [N·m], (7,).
        jacobian: the handle's Jacobian (6, 7), rows [linear; angular] (``ArmModel.jacobian``).
    """
    j = np.asarray(jacobian, dtype=float)
    wrench = np.linalg.solve(j @ j.T + _REGULARISATION * np.eye(6), j @ tau)
    return wrench[:3]


def cap_scale_reference(
    tau: np.ndarray, jacobian: np.ndarray, tau_max: np.ndarray, force_max: float
) -> float:
    """The scale s ∈ [0, 1] of ``cap_master_torque``, in numpy: the law as it reads.

    The loop runs its compiled twin, ``kernels.cap_scale``, which equals this
    (``tests/control/test_kernels.py``).
    """
    tau = np.asarray(tau, dtype=float)
    if not np.all(np.isfinite(tau)):
        return 1.0
    biggest = np.abs(tau)
    if not np.any(biggest):
        return 1.0
    scale = 1.0
    over = biggest > tau_max
    if np.any(over):
        scale = float(np.min(tau_max[over] / biggest[over]))
    try:
        force = float(np.linalg.norm(handle_force(tau, jacobian)))
    except np.linalg.LinAlgError:
        force = math.inf
    if not math.isfinite(force):  # a broken Jacobian bounds nothing: render nothing
        return 0.0
    if force * scale > force_max:
        scale = force_max / force
    return min(scale, 1.0)


def cap_master_torque(
    tau: np.ndarray, jacobian: np.ndarray, tau_max: np.ndarray, force_max: float
) -> tuple[np.ndarray, float]:
    """(capped torque [N·m] (7,), scale s ∈ [0, 1]): ``s · tau`` with the largest ``s``
    that keeps every |s τ_i| ≤ ``tau_max``_i and the handle force ≤ ``force_max`` [N]
    (``cap_scale_reference``, here through its compiled twin ``kernels.cap_scale``).

    ``s == 1`` (``tau`` returned as is) when the cap does not bite. A non-finite
    ``tau`` passes unchanged, for the safety stage to latch ``non_finite``; a broken
    Jacobian gives s = 0. This never raises.
    """
    tau = np.asarray(tau, dtype=float)
    j = np.asarray(jacobian, dtype=float)
    limit = np.asarray(tau_max, dtype=float)
    if tau.shape == (7,) and j.shape == (6, 7) and limit.shape == (7,):
        scale = kernels().cap_scale(tau, j, limit, float(force_max), _REGULARISATION)
    else:
        scale = cap_scale_reference(tau, j, limit, force_max)
    if scale >= 1.0:
        return tau, 1.0
    return tau * scale, scale
