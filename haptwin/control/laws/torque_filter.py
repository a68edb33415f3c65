"""Kalman filter of the slave's joint torques (§IV-E, eqs. 4-5) and its calibration.

State per tick: x = [τᵀ, τ̇ᵀ]ᵀ (14), observation z = τ (7), constant-rate model

    F = [[I, Δt I], [0, I]],   H = [I, 0],

Q from a white torque-acceleration density per joint, R diagonal. With constant F, H,
Q, R the gain converges to the steady-state gain of the discrete algebraic Riccati
equation; the loop runs that converged gain (``TorqueKalmanFilter``), and filterpy's
``KalmanFilter`` stays the reference (``reference_filter``); tests check they agree.

The joints do not interact (F, H, Q and R are the same 2 × 2 blocks per joint), so the
Riccati equation is seven equations of 2 × 2, solved at once by the doubling algorithm
(``riccati_per_joint``): it squares the Riccati recursion's horizon at each step and
converges in about ten. The master solves it when coupling engages, inside a tick
(``ArmLoop``), with the slave's noise: measured here on a quiet machine, 0.33 ms
(median of 30 random noises; 1.6 ms at most) against 0.88 ms (2.7 ms) for scipy's
14 × 14 ``solve_discrete_are``, which stays the reference in the tests.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from haptwin.control.config import KalmanNoise
from haptwin.control.finite import all_finite
from haptwin.control.laws.compiled import kernels
from haptwin.errors import ConfigError

if TYPE_CHECKING:  # filterpy imports scipy.stats (about 1 s): only the reference needs it
    from filterpy.kalman import KalmanFilter

N_JOINTS = 7


def transition(dt: float) -> np.ndarray:
    """State transition F (14, 14) for tick length ``dt`` [s]."""
    f = np.eye(2 * N_JOINTS)
    f[:N_JOINTS, N_JOINTS:] = dt * np.eye(N_JOINTS)
    return f


def observation() -> np.ndarray:
    """Observation model H (7, 14): the sensor sees τ, not τ̇."""
    return np.hstack([np.eye(N_JOINTS), np.zeros((N_JOINTS, N_JOINTS))])


def process_covariance(density: np.ndarray, dt: float) -> np.ndarray:
    """Q (14, 14) of white torque acceleration with spectral ``density`` [(N·m)²/s³], (7,).

    Per joint the discretised block is ``s [[Δt³/3, Δt²/2], [Δt²/2, Δt]]``.
    """
    s = np.diag(np.asarray(density, dtype=float))
    q = np.zeros((2 * N_JOINTS, 2 * N_JOINTS))
    q[:N_JOINTS, :N_JOINTS] = s * dt**3 / 3
    q[:N_JOINTS, N_JOINTS:] = q[N_JOINTS:, :N_JOINTS] = s * dt**2 / 2
    q[N_JOINTS:, N_JOINTS:] = s * dt
    return q


def measurement_covariance(variance: np.ndarray) -> np.ndarray:
    """R (7, 7): independent sensor noise per joint [(N·m)²]."""
    return np.diag(np.asarray(variance, dtype=float))


def steady_state(noise: KalmanNoise, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Converged (gain K (14, 7), prior covariance P⁻ (14, 14), posterior P⁺ (14, 14)).

    Solved once per noise model and period (``riccati_per_joint``); each call gets its
    own copies."""
    return tuple(a.copy() for a in _steady_state(_noise_key(noise), float(dt)))


def _noise_key(noise: KalmanNoise) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return tuple(map(float, noise.process)), tuple(map(float, noise.measurement))


@functools.lru_cache(maxsize=16)
def _steady_state(
    key: tuple[tuple[float, ...], tuple[float, ...]], dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    blocks = riccati_per_joint(np.array(key[0]), np.array(key[1]), dt)
    prior = np.zeros((2 * N_JOINTS, 2 * N_JOINTS))
    joints = np.arange(N_JOINTS)
    for a in range(2):
        for b in range(2):
            prior[joints + a * N_JOINTS, joints + b * N_JOINTS] = blocks[:, a, b]
    h, r = observation(), measurement_covariance(np.array(key[1]))
    s = h @ prior @ h.T + r
    gain = prior @ h.T @ np.linalg.inv(s)
    posterior = prior - gain @ s @ gain.T
    return gain, prior, posterior


#: The doubling steps ``riccati_per_joint`` takes at most (it needs about ten).
RICCATI_MAX_STEPS = 60


def riccati_per_joint(density: np.ndarray, variance: np.ndarray, dt: float) -> np.ndarray:
    """The prior covariance P⁻ (7, 2, 2) of each joint's steady-state filter: the
    stabilising solution of P = F P Fᵀ − F P Hᵀ (H P Hᵀ + r)⁻¹ H P Fᵀ + Q for the joint's
    2 × 2 blocks (``process_covariance``'s ``density`` [(N·m)²/s³] and the sensor
    ``variance`` [(N·m)²], (7,) each).

    The doubling algorithm (Anderson & Moore, *Optimal Filtering*, 1979, on doubling
    for the Riccati equation; in its structure-preserving form, Chu, Fan & Lin, Linear
    Algebra Appl. 396:55-80, 2005): with A = Fᵀ, G = Hᵀ r⁻¹ H and X₀ = Q, each step
    W = (I + G X)⁻¹, X ← X + Aᵀ X W A, G ← G + A W G Aᵀ, A ← A W A doubles the horizon
    of the recursion X converges along. ``ConfigError`` if it does not settle.
    """
    s, r = np.asarray(density, dtype=float), np.asarray(variance, dtype=float)
    n = s.size
    a = np.zeros((n, 2, 2))
    a[:, 0, 0] = a[:, 1, 1] = 1.0
    a[:, 1, 0] = dt  # Fᵀ
    g = np.zeros((n, 2, 2))
    g[:, 0, 0] = 1.0 / r
    x = np.empty((n, 2, 2))
    x[:, 0, 0] = s * dt**3 / 3
    x[:, 0, 1] = x[:, 1, 0] = s * dt**2 / 2
    x[:, 1, 1] = s * dt
    eye = np.eye(2)
    for _ in range(RICCATI_MAX_STEPS):
        w = np.linalg.inv(eye + g @ x)
        aw, at = a @ w, np.swapaxes(a, 1, 2)
        step = at @ x @ w @ a
        x = x + step
        g = g + aw @ g @ at
        a = aw @ a
        if np.all(np.abs(step) <= 1e-14 * np.abs(x)):
            return x
    raise ConfigError("kalman", "the torque filter's Riccati equation did not settle")


def reference_filter(
    noise: KalmanNoise, dt: float, z0: np.ndarray, covariance: np.ndarray | None = None
) -> KalmanFilter:
    """filterpy's ``KalmanFilter`` set up with the same model, started at τ = z0, τ̇ = 0.

    ``covariance`` is the initial P (default: the converged posterior, so it matches
    ``TorqueKalmanFilter`` from the first tick).
    """
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=2 * N_JOINTS, dim_z=N_JOINTS)
    kf.F = transition(dt)
    kf.H = observation()
    kf.Q = process_covariance(np.asarray(noise.process), dt)
    kf.R = measurement_covariance(np.asarray(noise.measurement))
    kf.x = np.concatenate([np.asarray(z0, dtype=float), np.zeros(N_JOINTS)]).reshape(-1, 1)
    kf.P = steady_state(noise, dt)[2] if covariance is None else np.array(covariance, dtype=float)
    return kf


class TorqueKalmanFilter:
    """The eq. 4-5 filter at its converged gain: ``x⁺ = x⁻ + K (z − H x⁻)``, ``x⁻ = F x⁺``.

    Per tick that is ``x ← A x + K z`` with ``A = (I − K H) F``: two small matrix
    products, run by the compiled ``kernels.affine_update``.
    """

    def __init__(self, noise: KalmanNoise, dt: float) -> None:
        kernels()  # loaded before any tick (``control.laws.compiled``)
        self.noise = noise
        self.dt = dt
        self.gain, self.prior_covariance, self.posterior_covariance = steady_state(noise, dt)
        f, h = transition(dt), observation()
        self._a = (np.eye(2 * N_JOINTS) - self.gain @ h) @ f
        self._x = np.zeros(2 * N_JOINTS)

    def reset(self, z0: np.ndarray) -> None:
        """Start at τ = ``z0`` [N·m], (7,), τ̇ = 0."""
        self._x[:N_JOINTS] = z0
        self._x[N_JOINTS:] = 0.0

    def update(self, z: np.ndarray) -> np.ndarray:
        """Predict (eq. 4) and correct with the measurement ``z`` [N·m], (7,) (eq. 5).

        Returns the filtered torque [N·m], (7,) (a view, valid until the next call).
        A non-finite ``z`` is skipped (prediction only), so one bad sample cannot poison
        the state.
        """
        z = np.asarray(z, dtype=float)
        if z.shape == (N_JOINTS,) and all_finite(z):
            self._x = kernels().affine_update(self._a, self._x, self.gain, z)
        else:
            self._x = transition(self.dt) @ self._x
        return self._x[:N_JOINTS]

    @property
    def state(self) -> np.ndarray:
        """Posterior state [τ; τ̇], (14,)."""
        return self._x.copy()


def bandwidth_hz(noise: KalmanNoise, dt: float) -> np.ndarray:
    """Approximate natural frequency [Hz], (7,), of the steady filter: (s / (R Δt))^¼ / 2π."""
    s, r = np.asarray(noise.process), np.asarray(noise.measurement)
    return (s / (r * dt)) ** 0.25 / (2 * np.pi)


def noise_for_bandwidth(
    variance: np.ndarray, bandwidth: float | np.ndarray, dt: float
) -> np.ndarray:
    """Process density [(N·m)²/s³] giving the steady filter natural frequency ``bandwidth`` [Hz]."""
    omega = 2 * np.pi * np.asarray(bandwidth, dtype=float)
    return np.asarray(variance, dtype=float) * dt * omega**4


#: Natural frequency [Hz] the calibrated filter is tuned to by default.
DEFAULT_BANDWIDTH_HZ = 20.0


def calibrate(
    samples: np.ndarray, dt: float, bandwidth: float = DEFAULT_BANDWIDTH_HZ, window: int = 21
) -> KalmanNoise:
    """Estimate R and Q from a short sample of torque sensor data, as the paper did.

    ``samples`` [N·m], (N, 7), are τ_J − g(q) at ``dt`` spacing: a second or two with
    the slave at rest or moving slowly. R is each joint's noise variance: the variance
    of the residual around a centred moving average of ``window`` samples, corrected for
    the share of noise the average keeps. Q follows from R and the filter's natural
    frequency ``bandwidth`` [Hz]: for the constant-rate model the steady filter's
    natural frequency is (s / (R Δt))^¼, so s = R Δt (2π f)⁴. A noisier sensor thus
    gets a proportionally larger Q and the same 20 Hz response (about 10 ms of lag),
    fast enough for the paper's low-speed task and still attenuating the noise.
    """
    if not (np.isfinite(bandwidth) and 0.5 <= bandwidth <= 200.0):
        raise ConfigError("calibration.bandwidth", f"must lie in [0.5, 200] Hz, got {bandwidth}")
    z = np.asarray(samples, dtype=float)
    if z.ndim != 2 or z.shape[1] != N_JOINTS:
        raise ConfigError("calibration.samples", f"must have shape (N, 7), got {z.shape}")
    if z.shape[0] < 5 * window:
        raise ConfigError(
            "calibration.samples", f"need at least {5 * window} samples, got {z.shape[0]}"
        )
    if not np.all(np.isfinite(z)):
        raise ConfigError("calibration.samples", "contain non-finite values")
    kernel = np.ones(window) / window
    trend = np.stack([np.convolve(z[:, j], kernel, mode="valid") for j in range(N_JOINTS)], axis=1)
    half = window // 2
    residual = z[half : half + len(trend)] - trend
    variance = np.maximum(residual.var(axis=0) / (1.0 - 1.0 / window), 1e-10)
    density = noise_for_bandwidth(variance, bandwidth, dt)
    return KalmanNoise(
        process=tuple(float(v) for v in density), measurement=tuple(float(v) for v in variance)
    )
