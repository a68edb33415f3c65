"""Compiled (numba) versions of the loop's steps where a profile shows numpy's per-call
overhead, not arithmetic, to be the cost.

Each kernel computes exactly what a pure numpy function elsewhere defines, and that
function stays the readable law; ``tests/control/test_kernels.py`` checks each pair on
random and edge-case inputs. A profile of ``haptwin bench``'s torque tick (py-spy,
30,000 ticks) put 30 % of the tick in the master cap alone, most of it in
``np.linalg.solve``'s checks and ``np.eye`` on a 6 × 6 system, and 8 % in the clamp and
rate limit's four ufunc calls on 7 numbers.

The kernels are compiled for their one signature when this module is imported, from
numba's cache when it has them (``cache=True``). It is imported through
``control.laws.compiled``, by the constructors of the loop's parts, so no first call inside
the 1 kHz loop waits for a compiler, and a process that runs no loop never imports numba.

| kernel | pure definition |
|---|---|
| ``cap_scale`` | ``master_cap.cap_scale_reference`` |
| ``handle_force_norm`` | ``np.linalg.norm(master_cap.handle_force(…))`` |
| ``slave_bounds`` | ``slave_saturation.bounds_reference`` |
| ``clamp_and_rate_limit`` | ``limits.clamp_and_rate_limit_reference`` |
| ``affine_update`` | ``A @ x + K @ z`` (``torque_filter.TorqueKalmanFilter.update``) |
| ``inside`` | ``bool(np.all((lo <= q) & (q <= hi)))`` (``safety.SafetyStage.check_joints``) |

The safety stage's joint check ran five ufunc calls on 7 numbers every tick of every arm
(10 µs of the simulation's 690 µs tick here); its common case, every joint clear of its
limits' margins, is ``inside``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Inputs are typed read-only, any layout: writable arrays, views and the read-only ones
# of cached gains all match the one compiled signature; outputs are new arrays.
_VEC = numba.types.Array(numba.float64, 1, "A", readonly=True)
_MAT = numba.types.Array(numba.float64, 2, "A", readonly=True)
_OUT = numba.float64[::1]


@numba.njit(numba.float64(_VEC, _MAT, numba.float64), cache=True)
def handle_force_norm(tau: np.ndarray, jacobian: np.ndarray, lam2: float) -> float:
    """‖``master_cap.handle_force(tau, jacobian)``‖ [N]: the force part of the wrench w
    that solves (J Jᵀ + λ² I) w = J τ, by Gaussian elimination with partial pivoting
    (what ``np.linalg.solve``'s LAPACK ``gesv`` does); ``inf`` for a singular system."""
    n = tau.shape[0]
    m = jacobian.shape[0]
    system = np.empty((m, m + 1))
    for r in range(m):
        for c in range(m):
            acc = 0.0
            for k in range(n):
                acc += jacobian[r, k] * jacobian[c, k]
            system[r, c] = acc
        system[r, r] += lam2
        acc = 0.0
        for k in range(n):
            acc += jacobian[r, k] * tau[k]
        system[r, m] = acc
    for col in range(m):
        pivot = col
        for r in range(col + 1, m):
            if abs(system[r, col]) > abs(system[pivot, col]):
                pivot = r
        if system[pivot, col] == 0.0:
            return math.inf
        if pivot != col:
            for c in range(m + 1):
                system[col, c], system[pivot, c] = system[pivot, c], system[col, c]
        for r in range(col + 1, m):
            f = system[r, col] / system[col, col]
            for c in range(col, m + 1):
                system[r, c] -= f * system[col, c]
    wrench = np.empty(m)
    for r in range(m - 1, -1, -1):
        acc = system[r, m]
        for c in range(r + 1, m):
            acc -= system[r, c] * wrench[c]
        wrench[r] = acc / system[r, r]
    return math.sqrt(wrench[0] ** 2 + wrench[1] ** 2 + wrench[2] ** 2)


@numba.njit(numba.float64(_VEC, _MAT, _VEC, numba.float64, numba.float64), cache=True)
def cap_scale(
    tau: np.ndarray, jacobian: np.ndarray, tau_max: np.ndarray, force_max: float, lam2: float
) -> float:
    """The scale s ∈ [0, 1] of ``master_cap.cap_master_torque``: the largest s with every
    |s τ_i| ≤ ``tau_max``_i and the handle force of s τ (``handle_force_norm``) ≤
    ``force_max`` [N]; 1 for a non-finite or zero ``tau``, 0 for a Jacobian that bounds
    nothing.
    """
    n = tau.shape[0]
    biggest = 0.0
    for i in range(n):
        if not math.isfinite(tau[i]):
            return 1.0
        biggest = max(biggest, abs(tau[i]))
    if biggest == 0.0:
        return 1.0
    scale = 1.0
    for i in range(n):
        a = abs(tau[i])
        if a > tau_max[i]:
            scale = min(scale, tau_max[i] / a)
    force = handle_force_norm(tau, jacobian, lam2)
    if not math.isfinite(force):
        return 0.0
    if force * scale > force_max:
        scale = force_max / force
    return min(scale, 1.0)


@numba.njit(numba.float64(numba.float64, numba.float64), cache=True, inline="always")
def _minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats: NaN if either is NaN."""
    return a if (a != a or a <= b) else b


@numba.njit(numba.float64(numba.float64, numba.float64), cache=True, inline="always")
def _maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats: NaN if either is NaN."""
    return a if (a != a or a >= b) else b


@numba.njit(_OUT(_VEC, _VEC, _VEC, numba.float64, _VEC), cache=True)
def clamp_and_rate_limit(
    tau: np.ndarray, tau_last: np.ndarray, tau_max: np.ndarray, max_step: float, tau_min: np.ndarray
) -> np.ndarray:
    """``limits.clamp_and_rate_limit_reference``: clamp ``tau`` to [``tau_min``,
    ``tau_max``], then move at most ``max_step`` from ``tau_last``; a new array."""
    out = np.empty(tau.shape[0])
    for i in range(tau.shape[0]):
        v = _minimum(tau[i], tau_max[i])
        v = _maximum(v, tau_min[i])
        v = _minimum(v, tau_last[i] + max_step)
        out[i] = _maximum(v, tau_last[i] - max_step)
    return out


@numba.njit(numba.boolean(_VEC, _VEC, _VEC), cache=True)
def inside(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """True when every ``q[i]`` is within [``lo[i]``, ``hi[i]``] (a NaN is not)."""
    for i in range(q.shape[0]):
        if not (lo[i] <= q[i] <= hi[i]):
            return False
    return True


@numba.njit(_OUT(_MAT, _VEC, _MAT, _VEC), cache=True)
def affine_update(a: np.ndarray, x: np.ndarray, k: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``a @ x + k @ z``, a new array (the steady Kalman filter's step, eqs. 4-5)."""
    out = np.empty(a.shape[0])
    for r in range(a.shape[0]):
        acc = 0.0
        for c in range(a.shape[1]):
            acc += a[r, c] * x[c]
        for c in range(k.shape[1]):
            acc += k[r, c] * z[c]
        out[r] = acc
    return out


@numba.njit(
    numba.int64(
        numba.float64[:, ::1], numba.float64, numba.boolean, _VEC, _VEC, _VEC, _VEC, _MAT,
        numba.float64, numba.float64,
    ),
    cache=True,
)  # fmt: skip
def slave_bounds(
    out: np.ndarray,
    h: float,
    new: bool,
    q_ref: np.ndarray,
    q_master: np.ndarray,
    dq_master: np.ndarray,
    packet_dq: np.ndarray,
    limits: np.ndarray,
    shift: float,
    k: float,
) -> int:
    """``slave_saturation.bounds_reference``: writes the ramped bounds q̇_max and q̈_max
    into ``out`` (2, 7) and returns the master's breach bits (1 velocity, 2
    acceleration). ``limits`` (4, 7): q̇_max lower, upper, q̈_max lower, upper."""
    bits = 0
    for i in range(q_ref.shape[0]):
        r = math.tanh(k * (abs(q_ref[i] - q_master[i]) - shift))
        dq_max = 0.5 * (limits[1, i] + limits[0, i] - (limits[1, i] - limits[0, i]) * r)
        ddq_max = 0.5 * (limits[3, i] + limits[2, i] - (limits[3, i] - limits[2, i]) * r)
        out[0, i] = dq_max
        out[1, i] = ddq_max
        if abs(dq_master[i]) > dq_max:
            bits |= 1
        if new and abs(dq_master[i] - packet_dq[i]) > ddq_max * h:
            bits |= 2
    return bits
