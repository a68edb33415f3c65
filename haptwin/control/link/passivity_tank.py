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
- a tank below full extracts energy from its arm by a damping b · λ on the joint, with
  λ = 1 up to H_d, falling linearly to 0 at H_max (on the master: from the operator,
  Franken et al.'s energy injection; b = 0 on the slave, which should not be slowed).
  The master harvests while it is below full, not only below H_d: it sends only the
  surplus above H_d, so a harvest that stopped at H_d would send the slave almost
  nothing, and under joint torque coupling (k_τ < 1, eqs. 4–6) the operator's work
  against the rendered torque alone is less than the slave's PD spends;
- a tank above H_max discards the excess (the bound that keeps a long free motion from
  storing energy that a sudden contact could release); that is the ``dissipated`` energy.

The observed energy of the port is the tank level H, passive while H ≥ 0.
"""

from __future__ import annotations

import numpy as np

from haptwin.errors import ConfigError


class TankPort:
    """One arm's energy tank per joint (module docstring: Franken et al. 2011).

    Args:
        dt: tick length Δt [s].
        rate_max: the safety stage's torque-rate limit [N·m/s], for the reserve.
        initial: H(0) = H_d, the desired level [J].
        low: H_low, the level the tank keeps [J].
        high: H_max [J].
        share: β, the fraction of the surplus above H_d sent per tick.
        harvest_damping: b [N·m·s/rad], full up to H_d and none at H_max (0 on the slave).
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
    ) -> None:
        if not (isinstance(dt, float) and 0.0 < dt <= 0.1):
            raise ConfigError("passivity.dt", f"must be in (0, 0.1] s, got {dt!r}")
        if not (0.0 <= low < initial <= high) or not (0.0 <= share <= 1.0):
            raise ConfigError(
                "passivity.tank", "needs 0 <= low < initial <= high and 0 <= share <= 1"
            )
        if not (rate_max > 0 and harvest_damping >= 0):
            raise ConfigError("passivity.tank", "rate_max must be > 0, harvest_damping >= 0")
        self.dt = dt
        self.level = np.full(7, float(initial))
        self.desired, self.low, self.high, self.share = initial, low, high, share
        self.harvest_damping = harvest_damping
        self._half_over_rate = 0.5 / rate_max
        self._last = np.zeros(7)
        self._sent = np.zeros(7)
        self._received = np.zeros(7)
        self._dissipated = np.zeros(7)

    @property
    def outgoing(self) -> np.ndarray:
        return self._sent.copy()

    @property
    def observed(self) -> np.ndarray:
        return self.level.copy()

    @property
    def dissipated(self) -> np.ndarray:
        return self._dissipated.copy()

    def shape(self, tau: np.ndarray, dq: np.ndarray, incoming: np.ndarray | None) -> np.ndarray:
        if incoming is not None:
            fresh = np.maximum(0.0, np.asarray(incoming, dtype=float) - self._received)
            self.level += fresh
            self._received += fresh
        surplus = self.share * np.maximum(0.0, self.level - self.desired)
        self.level -= surplus
        self._sent += surplus
        tau = np.asarray(tau, dtype=float)
        dq = np.asarray(dq, dtype=float)
        if self.harvest_damping > 0:
            span = max(self.high - self.desired, 1e-12)  # H_d = H_max: a step at H_max
            lack = np.clip((self.high - self.level) / span, 0.0, 1.0)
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
