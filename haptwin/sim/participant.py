"""Simulated participants: how one person's hand and habits differ from another's."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from haptwin.errors import ConfigError


@dataclass(frozen=True)
class Participant:
    """One simulated operator's parameters.

    Translational hand impedance lies within published human-arm ranges
    (100-1000 N/m; Mussa-Ivaldi et al. 1985, Burdet et al. 2001); the grip's rotational
    stiffness is that of a firm two-handed hold (about 10 N·m/rad).

    Attributes:
        stiffness: translational hand stiffness [N/m].
        damping: translational hand damping [N·s/m].
        rot_stiffness: grip stiffness keeping the peg upright [N·m/rad].
        rot_damping: [N·m·s/rad].
        elbow_stiffness: the second hand holding the master's elbow [N/m].
        elbow_damping: [N·s/m].
        speed: movement-time scale; 1 is nominal, 1.3 moves 30 % faster.
        tremor: standard deviation of the hand's physiological tremor force [N].
        tremor_hz: tremor centre frequency [Hz] (physiological tremor, 8-12 Hz).
        reaction: delay [s] between seeing a sub-goal reached and starting the next move.
    """

    stiffness: float = 500.0
    damping: float = 35.0
    rot_stiffness: float = 12.0
    rot_damping: float = 0.75
    elbow_stiffness: float = 200.0
    elbow_damping: float = 20.0
    speed: float = 1.0
    tremor: float = 0.3
    tremor_hz: float = 10.0
    reaction: float = 0.2

    def __post_init__(self) -> None:
        bounds = {
            "stiffness": (100.0, 1000.0),
            "damping": (5.0, 100.0),
            "rot_stiffness": (0.5, 20.0),
            "rot_damping": (0.05, 5.0),
            "elbow_stiffness": (0.0, 1000.0),
            "elbow_damping": (0.0, 100.0),
            "speed": (0.3, 3.0),
            "tremor": (0.0, 3.0),
            "tremor_hz": (4.0, 15.0),
            "reaction": (0.0, 1.0),
        }
        for name, (low, high) in bounds.items():
            value = getattr(self, name)
            if not (
                isinstance(value, int | float) and math.isfinite(value) and low <= value <= high
            ):
                raise ConfigError(
                    f"participant.{name}", f"must lie in [{low}, {high}], got {value!r}"
                )

    @classmethod
    def draw(cls, seed: int) -> Participant:
        """A participant drawn from ``seed``: the same seed always gives the same person."""
        if not isinstance(seed, int) or seed < 0:
            raise ConfigError("participant_seed", f"must be a non-negative integer, got {seed!r}")
        rng = np.random.default_rng([seed, 0x9A27])
        stiffness = float(rng.uniform(300.0, 800.0))
        return cls(
            stiffness=stiffness,
            damping=float(2.0 * 0.7 * math.sqrt(stiffness * rng.uniform(1.5, 3.0))),
            rot_stiffness=float(rng.uniform(8.0, 16.0)),
            rot_damping=float(rng.uniform(0.5, 1.0)),
            elbow_stiffness=float(rng.uniform(100.0, 300.0)),
            elbow_damping=float(rng.uniform(15.0, 30.0)),
            speed=float(rng.uniform(0.8, 1.25)),
            tremor=float(rng.uniform(0.1, 0.5)),
            tremor_hz=float(rng.uniform(8.0, 12.0)),
            reaction=float(rng.uniform(0.15, 0.3)),
        )

    def as_dict(self) -> dict[str, float]:
        """Plain values, for logs and JSON."""
        return asdict(self)
