"""Joint torque sensor model: the true link-side torque plus bias e(q) and Gaussian noise.

The paper (§IV-E) reports, after filtering, residual torques e(q) below about 1 N·m that
depend on the joint configuration. The simulated sensor reproduces that artefact as a
smooth, seeded function of q, bounded by ``bias_max``, and adds white noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haptwin.errors import ConfigError

_BIAS_TERMS = 2


@dataclass(frozen=True)
class SensorConfig:
    """Torque sensor imperfections, per arm.

    Per joint, so that the wrist's smaller sensors (12 N·m joints) carry
    proportionally smaller absolute errors than the 87 N·m joints.

    Attributes:
        noise_std: standard deviation of white noise per joint [N·m], (7,).
        bias_max: bound on |e_i(q)| per joint [N·m], (7,).
        noise: add the noise. bias: add the bias.
    """

    noise_std: tuple[float, ...] = (0.08, 0.08, 0.08, 0.08, 0.04, 0.04, 0.04)
    bias_max: tuple[float, ...] = (0.8, 0.8, 0.8, 0.8, 0.4, 0.4, 0.4)
    noise: bool = True
    bias: bool = True

    def __post_init__(self) -> None:
        for name in ("noise_std", "bias_max"):
            value = getattr(self, name)
            if isinstance(value, int | float):
                value = (float(value),) * 7
                object.__setattr__(self, name, value)
            arr = np.asarray(value, dtype=float)
            if arr.shape != (7,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ConfigError(f"sensor.{name}", f"must be 7 finite numbers >= 0, got {value!r}")

    @classmethod
    def ideal(cls) -> SensorConfig:
        """A perfect sensor: no noise, no bias."""
        return cls(noise=False, bias=False)


class TorqueSensorModel:
    """Seeded sensor imperfections for one arm.

    ``e_i(q) = sum_k a_ik sin(w_ik · q + phi_ik)`` with ``sum_k a_ik <= bias_max``.
    """

    def __init__(self, config: SensorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        share = rng.uniform(0.5, 1.0, (7, _BIAS_TERMS))
        bias_max = np.asarray(config.bias_max, dtype=float)[:, None]
        self._amplitude = bias_max * share / share.sum(axis=1, keepdims=True)
        self._noise_std = np.asarray(config.noise_std, dtype=float)
        self._noise = np.zeros((0, 7))
        self._next_noise = 0
        self._frequency = rng.normal(0.0, 0.6, (7, _BIAS_TERMS, 7))
        self._phase = rng.uniform(0.0, 2 * np.pi, (7, _BIAS_TERMS))
        # The same sums as flat matrices: one product per tick instead of a 3-D one.
        self._w = self._frequency.reshape(7 * _BIAS_TERMS, 7)
        self._phi = self._phase.reshape(-1)
        self._sum = np.kron(np.eye(7), np.ones(_BIAS_TERMS)) * self._amplitude.reshape(-1)
        self._angle = np.zeros(7 * _BIAS_TERMS)  # w · q + φ, rewritten by each ``bias``

    def bias(self, q: np.ndarray) -> np.ndarray:
        """Configuration-dependent bias e(q) [N·m], (7,)."""
        angle = np.matmul(self._w, q, out=self._angle)
        angle += self._phi
        return self._sum @ np.sin(angle, out=angle)

    def measure(self, tau_true: np.ndarray, q: np.ndarray) -> np.ndarray:
        """What the sensor reports [N·m], (7,), for the true link-side torque."""
        if self.config.bias:
            out = tau_true + self.bias(q)
        else:
            out = np.array(tau_true, dtype=float)
        if self.config.noise:
            if self._next_noise == len(self._noise):  # draw 1000 ticks of noise at once
                self._noise = self._noise_std * self._rng.standard_normal((1000, 7))
                self._next_noise = 0
            out += self._noise[self._next_noise]
            self._next_noise += 1
        return out
