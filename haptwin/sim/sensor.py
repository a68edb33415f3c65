"""Joint torque sensor model: the true link-side torque plus bias e(q) and Gaussian noise.

The paper (§IV-E) reports, after filtering, residual torques e(q) below about 1 N·m that
depend on the joint configuration. The simulated sensor reproduces that artefact as a
smooth, seeded function of q, bounded by ``bias_max``, and adds white noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from haptwin.errors import ConfigError

_BIAS_TERMS = 2


@dataclass(frozen=True)
class SensorConfig:
    """Torque sensor imperfections, per arm.

    Attributes:
        noise_std: standard deviation of white noise per joint [N·m].
        bias_max: bound on |e_i(q)| per joint [N·m].
        noise: add the noise. bias: add the bias.
    """

    noise_std: float = 0.08
    bias_max: float = 0.8
    noise: bool = True
    bias: bool = True

    def __post_init__(self) -> None:
        for name in ("noise_std", "bias_max"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"sensor.{name}", f"must be a finite number >= 0, got {value!r}")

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
        self._amplitude = config.bias_max * share / share.sum(axis=1, keepdims=True)
        self._frequency = rng.normal(0.0, 0.6, (7, _BIAS_TERMS, 7))
        self._phase = rng.uniform(0.0, 2 * np.pi, (7, _BIAS_TERMS))

    def bias(self, q: np.ndarray) -> np.ndarray:
        """Configuration-dependent bias e(q) [N·m], (7,)."""
        return np.sum(self._amplitude * np.sin(self._frequency @ q + self._phase), axis=1)

    def measure(self, tau_true: np.ndarray, q: np.ndarray) -> np.ndarray:
        """What the sensor reports [N·m], (7,), for the true link-side torque."""
        out = np.array(tau_true, dtype=float)
        if self.config.bias:
            out += self.bias(q)
        if self.config.noise and self.config.noise_std > 0:
            out += self._rng.normal(0.0, self.config.noise_std, 7)
        return out
