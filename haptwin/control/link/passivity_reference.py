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

import numpy as np

from haptwin.control.link.energy_account import TdpaObserver
from haptwin.errors import ConfigError

#: Rate [1/s] at which the reference's drift δ is given back, while energy is owed.
DRIFT_RETURN = 1.0
#: |τ_ext| [N·m] under which the world's torque is too small to cut a velocity by.
_TINY = 1e-9


class TdpaReferencePort(TdpaObserver):
    """The slave's energy observer and admittance passivity controller per joint, on its
    reference (module docstring).

    Args:
        dt: tick length Δt [s].
        drift_return: the rate [1/s] at which the drift δ is given back.
        allowance: E₀ [J], where the observer starts.
    """

    def __init__(
        self, dt: float, drift_return: float = DRIFT_RETURN, allowance: float = 0.0
    ) -> None:
        super().__init__(dt, allowance)
        if not (drift_return >= 0 and drift_return * dt < 1):
            raise ConfigError("passivity.drift_return", f"must be in [0, 1/dt), got {drift_return}")
        self.drift_return = float(drift_return)
        #: δ [rad], (7,): how far the reference lags the master's, from the cuts.
        self.drift = np.zeros(7)

    def reference(
        self,
        q_ref: np.ndarray,
        dq_ref: np.ndarray,
        push: np.ndarray,
        incoming: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The reference (q_d [rad], q̇_d [rad/s]) the slave's PD tracks, from the
        master's (``q_ref``, ``dq_ref``), the slave's torque on the world ``push``
        [N·m] and the master's latest ``outgoing`` (``None`` before the first); the
        tick's energy is booked here."""
        self.receive(incoming)
        velocity = np.asarray(dq_ref, dtype=float) - self.drift_return * self.drift
        push = np.asarray(push, dtype=float)
        power = push * velocity
        allowed = np.maximum(0.0, self.observed) / self.dt
        over = power > allowed
        if over.any():
            cut = np.where(np.abs(push) > _TINY, push, 1.0)
            self._dissipated += np.where(over, power - allowed, 0.0) * self.dt
            velocity = np.where(over, allowed / cut, velocity)
            power = push * velocity
        self.book(power)
        self.drift += self.dt * (velocity - np.asarray(dq_ref, dtype=float))
        return np.asarray(q_ref, dtype=float) + self.drift, velocity
