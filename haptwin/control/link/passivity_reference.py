"""The slave's TDPA port where the slave meets the world: on its reference, not its PD.

The master's TDPA port (``passivity.TdpaPort``) sits where the network meets the
operator's hand: velocity in, torque out (impedance causality), a variable damper on the
master's command. At the slave the network ends where the slave's arm meets the world,
and what reaches the world is the motion the link gives the slave's reference: the
position-force architecture of delayed TDPA (Ryu & Preusche, "Stable bilateral control
of teleoperators under time-varying communication delay: time domain passivity
approach", ICRA 2007; Artigas, Ryu, Preusche & Hirzinger, "Network representation and
passivity of delayed teleoperation systems", IROS 2011). Its port variables are the
reference velocity q̇_d the link delivers and the torque the world puts on the slave,
τ_ext (eqs. 4–5's input, what the master renders), so per joint

    p(n) = −τ_ext(n) · q̇_d(n)     (power from the network into the world)

and the slave's PD and arm stand between the reference and the world, outside the
energy the operator must pay for: the slave's motors follow the reference on their own
power, and what they spend on friction and on the gravity model's errors is dissipated
or held, not passed to the world. (Counted at the PD's own port, as ``TdpaPort`` does,
the slave may spend only what the operator put in, which under joint torque coupling is
only what the master renders; the slave then cannot follow in free motion.)

The observer is ``TdpaPort``'s, W(n) = E_in,peer(n − T(n)) − E_out(n), and the
controller is of admittance causality (torque in, velocity out): when this tick's p
would exceed what is owed, the reference velocity is cut to what is owed,

    q̇_d' = a(n) / (−τ_ext(n))   with   a(n) = max(0, W(n)) / Δt,

so that p' = a exactly and what is cut, (p − p') Δt, is the dissipated energy. The cut
leaves the reference behind the master's by δ (position drift, which TDPA's admittance
form always has; Artigas, Ryu & Preusche, "Position drift compensation in time domain
passivity based teleoperation", IROS 2010). δ is given back at the rate
``DRIFT_RETURN`` δ, a velocity the same observer lets through only while energy is owed.

Power scaling. Joint torque coupling renders k_τ of the slave's torque at about the
slave's velocity, so a joule at the slave's port is k_τ J at the master's (Colgate,
"Power and impedance scaling in bilateral manipulation", ICRA 1991). The master counts
its exchange through k_τ (``TdpaPort.set_power_scale``): it sends its input energy
divided by k_τ and books the slave's times k_τ, so the slave's port needs no k_τ.
"""

from __future__ import annotations

import math

import numpy as np

from haptwin.errors import ConfigError

#: Rate [1/s] at which the reference's drift δ is given back, while energy is owed.
DRIFT_RETURN = 1.0
#: |τ_ext| [N·m] under which the world's torque is too small to cut a velocity by.
_TINY = 1e-9


class TdpaReferencePort:
    """The slave's energy observer and admittance passivity controller per joint, on its
    reference (module docstring).

    Args:
        dt: tick length Δt [s].
        drift_return: the rate [1/s] at which the drift δ is given back.
    """

    def __init__(
        self, dt: float, drift_return: float = DRIFT_RETURN, allowance: float = 0.0
    ) -> None:
        if not (isinstance(dt, float) and 0.0 < dt <= 0.1):
            raise ConfigError("passivity.dt", f"must be in (0, 0.1] s, got {dt!r}")
        if not (drift_return >= 0 and drift_return * dt < 1):
            raise ConfigError("passivity.drift_return", f"must be in [0, 1/dt), got {drift_return}")
        if not (math.isfinite(allowance) and allowance >= 0):
            raise ConfigError("passivity.allowance", f"must be >= 0 J, got {allowance!r}")
        self.dt = dt
        self.allowance = float(allowance)
        self.drift_return = float(drift_return)
        self.e_in = np.zeros(7)
        self.e_out = np.zeros(7)
        self.peer_in = np.zeros(7)
        self._dissipated = np.zeros(7)
        #: δ [rad], (7,): how far the reference lags the master's, from the cuts.
        self.drift = np.zeros(7)

    @property
    def outgoing(self) -> np.ndarray:
        return self.e_in.copy()

    @property
    def observed(self) -> np.ndarray:
        return self.allowance + self.peer_in - self.e_out

    @property
    def dissipated(self) -> np.ndarray:
        return self._dissipated.copy()

    def reference(
        self,
        q_ref: np.ndarray,
        dq_ref: np.ndarray,
        push: np.ndarray,
        incoming: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The reference (q_d [rad], q̇_d [rad/s]) the slave's PD tracks, from the
        master's (``q_ref``, ``dq_ref``), the world's torque on the slave ``tau_ext``
        [N·m] and the master's latest ``outgoing`` (``None`` before the first); the
        tick's energy is booked here."""
        if incoming is not None:
            # jitter may reorder, loss may skip: the peer's input energy only grows
            np.maximum(self.peer_in, incoming, out=self.peer_in)
        velocity = np.asarray(dq_ref, dtype=float) - self.drift_return * self.drift
        push = np.asarray(push, dtype=float)
        power = push * velocity
        allowed = np.maximum(0.0, self.allowance + self.peer_in - self.e_out) / self.dt
        over = power > allowed
        if over.any():
            cut = np.where(np.abs(push) > _TINY, push, 1.0)
            shaped = np.where(over, allowed / cut, velocity)
            self._dissipated += np.where(over, power - allowed, 0.0) * self.dt
            velocity = shaped
            power = push * velocity
        self.e_out += self.dt * np.maximum(power, 0.0)
        self.e_in += self.dt * np.maximum(-power, 0.0)
        self.drift += self.dt * (velocity - np.asarray(dq_ref, dtype=float))
        return np.asarray(q_ref, dtype=float) + self.drift, velocity

    def shape(
        self,
        tau: np.ndarray,
        dq: np.ndarray,
        incoming: np.ndarray | None,
        peer_level: np.ndarray | None = None,
    ) -> np.ndarray:
        """The PD's command as it is: this port acts on the reference (``reference``)."""
        del dq, incoming, peer_level
        return tau

    def account(self, tau: np.ndarray, dq: np.ndarray) -> None:
        """Nothing: the port's energy is the reference's, booked in ``reference``."""
        del tau, dq
