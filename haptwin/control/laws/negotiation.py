"""Haptic negotiation: the master command as a weighted sum of its channels (§IV, [30])."""

from __future__ import annotations

import numpy as np

from haptwin.control.config import ChannelWeights


def negotiate(real: np.ndarray, virtual: np.ndarray, w_real: float, w_virtual: float) -> np.ndarray:
    """Master torque [N·m], (7,): ``w_real · τ_real + w_virtual · τ_virtual``.

    .. math:: \\tau_{cm} = w_r \\tau_{real} + w_v \\tau_{virtual}

    With the paper's equal weights (1, 1) this is the plain sum of §IV-C, and is
    computed as one (1.0 · x is exactly x in floating point: the same bits, one numpy
    call instead of three).
    """
    if w_real == 1.0 and w_virtual == 1.0:
        return real + virtual
    return w_real * real + w_virtual * virtual


class RampedWeights:
    """Channel weights that follow their targets at a bounded rate, so a change never steps.

    ``set_target`` takes a validated ``ChannelWeights`` (out-of-range values are refused
    by its constructor before anything changes); ``advance`` moves the live weights by at
    most ``rate · dt`` toward the targets.
    """

    def __init__(self, initial: ChannelWeights, rate: float) -> None:
        self.rate = rate
        self.target = initial
        self.real = initial.real
        self.virtual = initial.virtual

    def set_target(self, weights: ChannelWeights) -> None:
        """Ramp toward ``weights`` from the current live values."""
        if not isinstance(weights, ChannelWeights):
            raise TypeError("weights must be a ChannelWeights")
        self.target = weights

    def advance(self, dt: float) -> tuple[float, float]:
        """Move one tick of ``dt`` [s] toward the targets; returns the live (real, virtual)."""
        step = self.rate * dt
        self.real += min(max(self.target.real - self.real, -step), step)
        self.virtual += min(max(self.target.virtual - self.virtual, -step), step)
        return self.real, self.virtual
