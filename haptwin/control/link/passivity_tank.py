"""The two-layer approach per joint: an energy tank under the transparency layer.

Franken, Stramigioli, Misra, Secchi & Macchelli 2011, "Bilateral telemanipulation with
time delays: a two-layer approach combining passivity and transparency", IEEE T-RO
27(4). The transparency layer is the coupling law as it is (the slave's PD, eq. 3 or
eqs. 4–6 with the fixtures of eq. 1 on the master); the passivity layer below it lets a
torque reach the arm only while the side's tank can pay for it. Per joint, at tick n,
with the port's power into the arm p(n) = τ(n) q̇(n):

    H(n + 1) = H(n) − Δt p(n) + ΔH_recv(n) − ΔH_sent(n)

- energy the arm puts into the port (p < 0) fills the tank, energy it takes drains it;
- the tank sends ΔH_sent = β · max(0, H − H_d) to the peer each tick (the energy transfer
  protocol: a tank above its desired level H_d shares the surplus), as a cumulative sum
  that only grows, so a lost or overtaken packet only delays the peer's ΔH_recv;
- the command is saturated so that the tank never falls below H_low plus the reserve
  that the torque-rate limit's ramp to zero would spend (as in ``control.link.passivity``):
  when Δt p_d(n) exceeds what is left, τ = τ_d · (H − H_low − R) / (Δt p_d);
- a tank that is low, or whose peer's is, extracts energy from its arm by a damping
  b · λ on the joint (on the master: from the operator, Franken et al.'s energy
  injection; b = 0 on the slave, which should not be slowed), on demand:

      λ = clip(max((H_h − H) / (H_h − H_low), (H_h' − H_peer) / (H_h' − H_low)), 0, 1),

  with H_h = H_d / 2 (this tank's low mark), H_h' the peer's own low mark and H_peer the
  peer's tank level as its last record told (its observed energy, which the record
  carries anyway). The master must harvest for the slave too: the operator's work
  against the rendered torque alone is less than the slave's PD spends on friction and
  on its gravity model's errors, so the slave's tank drains unless the master refills
  it. The master's own tank is the smaller (``passivity.MASTER_TANK_LEVEL_J``): it sends
  all it holds above its H_d, since its motors only render and the energy is of use at
  the slave. While both tanks hold at least their low marks, nothing is damped:
  passivity costs the operator nothing when nothing needs it
  (the harvest used to act whenever the master's tank was below H_max, about always,
  and cost 36–58 % of the torque error at zero delay, ``bench/delay_sweep.py``);
- a tank above H_max discards the excess (the bound that keeps a long free motion from
  storing energy that a sudden contact could release); that is the ``dissipated`` energy.

Power scaling. Joint torque coupling renders κ = k_τ of the slave's torque on the
master's joint (eqs. 4–6), at about the slave's velocity: a joule at the slave's port is
κ J at the master's. The exchange counts through κ (``set_power_scale``: the master
sends ΔH_sent / κ and books what it receives times κ), which is passivity with respect to
the scaled port powers, P_m + κ P_s (Colgate 1991, "Power and impedance scaling in
bilateral manipulation", ICRA): the energy the slave spends is the master's times 1/κ,
as the coupling itself scales it. The other conditions exchange at κ = 1.

The observed energy of the port is the tank level H, passive while H ≥ 0.
"""

from __future__ import annotations

import numpy as np

from haptwin.control.link.energy_account import EnergyAccount
from haptwin.errors import ConfigError


class TankPort(EnergyAccount):
    """One arm's energy tank per joint (module docstring: Franken et al. 2011).

    Args:
        dt: tick length Δt [s].
        rate_max: the safety stage's torque-rate limit [N·m/s], for the reserve.
        initial: H(0) = H_d, the desired level [J].
        low: H_low, the level the tank keeps [J].
        high: H_max [J].
        share: β, the fraction of the surplus above H_d sent per tick.
        harvest_damping: b [N·m·s/rad], none while this tank and the peer's hold at least
            ``harvest_below``, full when either is at H_low (0 on the slave).
        harvest_below: H_h [J], the level under which a tank is low; ``None``: H_d / 2.
        peer_harvest_below: H_h' [J], the level under which the peer's tank is low (the
            peer's own H_h); ``None``: this tank's.
    """

    def __init__(
        self,
        dt: float,
        rate_max: float = float("inf"),
        initial: float = 0.1,
        low: float = 0.005,
        high: float = 1.0,
        share: float = 0.2,
        harvest_damping: float = 0.0,
        harvest_below: float | None = None,
        peer_harvest_below: float | None = None,
    ) -> None:
        super().__init__(dt)
        if not (0.0 <= low < initial <= high) or not (0.0 <= share <= 1.0):
            raise ConfigError(
                "passivity.tank", "needs 0 <= low < initial <= high and 0 <= share <= 1"
            )
        if not (rate_max > 0 and harvest_damping >= 0):
            raise ConfigError("passivity.tank", "rate_max must be > 0, harvest_damping >= 0")
        self.level = np.full(7, float(initial))
        self.desired, self.low, self.high, self.share = initial, low, high, share
        self.harvest_damping = harvest_damping
        self._half_over_rate = 0.5 / rate_max
        self._last = np.zeros(7)
        self._sent = np.zeros(7)
        self._received = np.zeros(7)
        #: The peer's tank level [J], (7,), as last told; at H_d until it is.
        self._peer_level = np.full(7, float(initial))
        #: H_h: the level under which a tank is low and the harvest acts.
        self.harvest_below = 0.5 * initial if harvest_below is None else float(harvest_below)
        if not low < self.harvest_below <= initial:
            raise ConfigError("passivity.tank", "needs low < harvest_below <= initial")
        self._per_span = 1.0 / (self.harvest_below - low)  # 1 / (H_h − H_low), for λ
        #: H_h of the peer's tank: the level under which the peer is low (its own H_h).
        self.peer_harvest_below = (
            self.harvest_below if peer_harvest_below is None else float(peer_harvest_below)
        )
        if not low < self.peer_harvest_below:
            raise ConfigError("passivity.tank", "needs low < peer_harvest_below")
        self._per_peer_span = 1.0 / (self.peer_harvest_below - low)

    @property
    def outgoing(self) -> np.ndarray:
        return self._sent.copy()

    @property
    def observed(self) -> np.ndarray:
        return self.level.copy()

    def shape(
        self,
        tau: np.ndarray,
        dq: np.ndarray,
        incoming: np.ndarray | None,
        peer_level: np.ndarray | None = None,
    ) -> np.ndarray:
        if peer_level is not None:
            self._peer_level[:] = peer_level  # a copy: the caller's buffer may be reused
        if incoming is not None:
            fresh = np.maximum(0.0, np.asarray(incoming, dtype=float) - self._received)
            self.level += fresh * self._scale
            self._received += fresh
        surplus = self.share * np.maximum(0.0, self.level - self.desired)
        self.level -= surplus
        self._sent += surplus / self._scale
        tau = np.asarray(tau, dtype=float)
        dq = np.asarray(dq, dtype=float)
        if self.harvest_damping > 0:
            own = (self.harvest_below - self.level) * self._per_span
            peer = (self.peer_harvest_below - self._peer_level) * self._per_peer_span
            lack = np.clip(np.maximum(own, peer), 0.0, 1.0)
            tau = tau - self.harvest_damping * lack * dq
        need = tau * dq * self.dt
        reserve = self._half_over_rate * self._last * self._last * np.abs(dq)
        left = np.maximum(0.0, self.level - self.low - reserve)
        over = need > left
        if not over.any():
            return tau
        scale = np.ones(7)
        scale[over] = left[over] / need[over]
        return tau * scale

    def account(self, tau: np.ndarray, dq: np.ndarray) -> None:
        self._last = np.array(tau, dtype=float)
        self.level -= self._last * np.asarray(dq, dtype=float) * self.dt
        excess = np.maximum(0.0, self.level - self.high)
        self._dissipated += excess
        self.level -= excess
