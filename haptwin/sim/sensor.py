"""Joint torque sensor model: the true link-side torque plus Gaussian noise; the
configuration of e(q), the gravity-model mismatch that the readings carry.

The paper (§IV-E) reports, after filtering, residual torques e(q) that depend on the
joint configuration and puts them down to an imprecise gravity model. The simulated
arms reproduce them physically (``sim.gravity_error``): their links are off from the
model, so ``τ_J − g(q)`` reads e(q) at rest. The sensor itself adds white noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from haptwin.errors import ConfigError


@dataclass(frozen=True)
class SensorConfig:
    """Torque sensor imperfections and the gravity-model mismatch, per arm.

    Noise is per joint, so that the wrist's smaller sensors (12 N·m joints) carry
    proportionally smaller absolute errors than the 87 N·m joints.

    Attributes:
        noise_std: standard deviation of white noise per joint [N·m], (7,).
        noise: add the noise.
        bias: give each arm its gravity-model mismatch e(q) (``sim.gravity_error``).
        bias_scale: size of the mismatch in units of the documented tolerances
            (``MASS_TOLERANCE``, ``COM_TOLERANCE``): 0 none, 1 nominal, 2 twice.
    """

    noise_std: tuple[float, ...] = (0.08, 0.08, 0.08, 0.08, 0.04, 0.04, 0.04)
    noise: bool = True
    bias: bool = True
    bias_scale: float = 1.0

    def __post_init__(self) -> None:
        value = self.noise_std
        if isinstance(value, int | float):
            value = (float(value),) * 7
            object.__setattr__(self, "noise_std", value)
        arr = np.asarray(value, dtype=float)
        if arr.shape != (7,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise ConfigError("sensor.noise_std", f"must be 7 finite numbers >= 0, got {value!r}")
        scale = self.bias_scale
        if isinstance(scale, bool) or not isinstance(scale, int | float):
            raise ConfigError("sensor.bias_scale", f"must be a number, got {scale!r}")
        if not (math.isfinite(scale) and 0 <= scale <= 5):
            raise ConfigError("sensor.bias_scale", f"must lie in [0, 5], got {scale}")

    @classmethod
    def ideal(cls) -> SensorConfig:
        """A perfect sensor on a perfectly modelled arm: no noise, no e(q)."""
        return cls(noise=False, bias=False)

    @property
    def mismatch_scale(self) -> float:
        """The gravity-model mismatch's scale in effect (0 when ``bias`` is off)."""
        return float(self.bias_scale) if self.bias else 0.0


#: Ticks of sensor noise drawn at once: the same stream as one draw per tick, 9 µs per
#: refill (a thousand at once took 91 µs, on one tick, for each arm).
NOISE_BLOCK_TICKS = 100


class TorqueSensorModel:
    """Seeded white noise of one arm's seven torque sensors."""

    def __init__(self, config: SensorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._noise_std = np.asarray(config.noise_std, dtype=float)
        self._noise = np.zeros((0, 7))
        self._next_noise = 0

    def measure(self, tau_true: np.ndarray) -> np.ndarray:
        """What the sensor reports [N·m], (7,), for the true link-side torque."""
        out = np.array(tau_true, dtype=float)
        if self.config.noise:
            if self._next_noise == len(self._noise):  # draw NOISE_BLOCK_TICKS at once
                self._noise = self._noise_std * self._rng.standard_normal((NOISE_BLOCK_TICKS, 7))
                self._next_noise = 0
            out += self._noise[self._next_noise]
            self._next_noise += 1
        return out
