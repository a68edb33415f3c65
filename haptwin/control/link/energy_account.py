"""What every passivity port keeps: its tick, the power scale of its exchange, what it
dissipated, and, for the TDPA's observers, the energy in and out of its port.

The ports themselves are ``passivity.TdpaPort`` (the master's), ``passivity_reference.
TdpaReferencePort`` (the slave's, on its reference) and ``passivity_tank.TankPort``.
"""

from __future__ import annotations

import math

import numpy as np

from haptwin.errors import ConfigError


def power_scale(scale: np.ndarray | float) -> np.ndarray:
    """The coupling's power scale κ as a (7,) vector in (0, 1]; ``ConfigError`` otherwise."""
    scale = np.broadcast_to(np.asarray(scale, dtype=float), (7,)).copy()
    if not np.all((scale > 0) & (scale <= 1)):
        raise ConfigError("passivity.power_scale", "must be in (0, 1] on every joint")
    return scale


class EnergyAccount:
    """A port's tick Δt [s], its exchange's power scale κ (1 until ``set_power_scale``)
    and the energy [J], (7,), its controller has dissipated."""

    def __init__(self, dt: float) -> None:
        if not (isinstance(dt, float) and 0.0 < dt <= 0.1):
            raise ConfigError("passivity.dt", f"must be in (0, 0.1] s, got {dt!r}")
        self.dt = dt
        self._dissipated = np.zeros(7)
        #: κ: a joule at this port is 1/κ J at the peer's (``set_power_scale``).
        self._scale = np.ones(7)

    def set_power_scale(self, scale: np.ndarray | float) -> None:
        """Count the energy exchanged with the peer through the coupling's power scale κ
        [-], (7,): what this port sends is 1/κ at the peer's, what it receives κ here."""
        self._scale = power_scale(scale)

    @property
    def dissipated(self) -> np.ndarray:
        return self._dissipated.copy()


class TdpaObserver(EnergyAccount):
    """The TDPA's energy observer of one port, per joint (``passivity``'s docstring): the
    energy its arm put in, ``e_in``, and took out, ``e_out``, the peer's input energy as
    last told, ``peer_in``, and an initial allowance E₀ [J]; W = E₀ + κ E_in,peer − E_out."""

    def __init__(self, dt: float, allowance: float = 0.0) -> None:
        super().__init__(dt)
        if not (math.isfinite(allowance) and allowance >= 0):
            raise ConfigError("passivity.allowance", f"must be >= 0 J, got {allowance!r}")
        self.allowance = float(allowance)
        self.e_in = np.zeros(7)
        self.e_out = np.zeros(7)
        self.peer_in = np.zeros(7)

    @property
    def outgoing(self) -> np.ndarray:
        return self.e_in / self._scale

    @property
    def observed(self) -> np.ndarray:
        return self.allowance + self.peer_in * self._scale - self.e_out

    def receive(self, incoming: np.ndarray | None) -> None:
        """Take the peer's latest ``outgoing`` (``None``: none yet). Jitter may reorder
        and loss may skip packets: the peer's input energy only grows."""
        if incoming is not None:
            np.maximum(self.peer_in, incoming, out=self.peer_in)

    def book(self, power: np.ndarray) -> None:
        """Book a tick of ``power`` [W], (7,), from the network into the world."""
        self.e_out += self.dt * np.maximum(power, 0.0)
        self.e_in += self.dt * np.maximum(-power, 0.0)
