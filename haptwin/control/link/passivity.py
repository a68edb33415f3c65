"""Time-domain passivity per joint over a delayed link (TDPA / TDPN).

The network between the two arms is everything that computes torques from the link: the
communication channel, the master's real channel (eq. 3 for joint angle coupling, eqs.
4–6 for joint torque coupling) and the virtual fixtures (eq. 1), since they all reach
the master's arm through one command, and the slave's reference. It meets the physical
world at two ports per joint, one on each arm (below, "Which ports").

The master runs a ``TdpaPort`` (Ryu, Kwon & Hannaford 2004, "Stable teleoperation with
time-domain passivity control", IEEE T-RA 20(2); its delayed form, Ryu, Artigas &
Preusche 2010, "A passive bilateral control scheme for a teleoperator with time-varying
communication delay", Mechatronics 20; and the time-delay power network of Artigas,
Ryu, Preusche & Hirzinger 2011, "Network representation and passivity of delayed
teleoperation systems", IROS). Per joint, at tick n with power p(n) = τ(n) q̇(n) from
the network into the arm:

    E_in(n)  = E_in(n−1)  + Δt · max(0, −p(n))     (energy the arm put into the network)
    E_out(n) = E_out(n−1) + Δt · max(0,  p(n))     (energy the network gave the arm)

``E_in`` travels to the other side with every packet; with the delayed value
``E_in_peer(n − T(n))`` the observed energy of this port's flow is

    W(n) = E_in_peer(n − T(n)) − E_out(n)

and the flow is passive while W ≥ 0 (the network gives no more than it was given). Lost
packets only delay the peer's value, which only grows, so loss and jitter never make W
larger than it is. The passivity controller is a variable damper on the arm's port
(impedance causality: velocity in, torque out), τ₂ = τ₁ − α q̇ with

    α(n) = (p₁(n) − a(n)) / q̇(n)²  when p₁(n) > a(n),  else 0,
    a(n) = max(0, E_in_peer(n − T(n)) − E_out(n − 1) − R(n)) / Δt,

so that this tick's output is at most what is still owed, less a reserve R(n), and only
what the observer shows was generated is dissipated (α q̇² Δt). The reserve is the energy
the safety stage's torque-rate limit r lets out while it ramps the last command τ(n−1) to
zero at the present velocity, R = τ(n−1)² |q̇(n)| / (2r): the controller cannot cut faster
than that ramp, so it keeps back what the ramp would spend. Since 0 ≤ a < p₁, the damper
scales τ₁ on that joint by a/p₁ ∈ [0, 1): it never adds torque. The energies are booked with the
command the safety stage let through (``account``), so a rate limit or a stop that held
more torque than the controller asked for shows up as a negative W, paid back next ticks.

Which ports. The master's port is where the network meets the operator's hand, and
``TdpaPort`` above runs there. The slave's is where the network meets the world: its
reference, not its PD (``passivity_reference.TdpaReferencePort``, the position-force
form of delayed TDPA), since the slave's motors follow the reference on their own power
and what they spend on friction and on the gravity model's errors never reaches the
world. (Counted at the slave's PD instead, the slave could spend only what the master
rendered; under joint torque coupling it did not follow in free motion and completed
0 of 5 headless trials, even at zero delay.)

Power scaling. Joint torque coupling scales the power between the ports by k_τ (eqs. 4–6:
a joule at the slave's port is k_τ J at the master's), so the master counts its exchange
through k_τ (``set_power_scale``, as the two-layer tanks do, ``passivity_tank``): it
sends its input energy over k_τ and books the slave's times k_τ.

Initial allowance. Each observer starts at W(0) = E₀ (``TDPA_ALLOWANCE_J``, the tanks'
initial level): the network may give out at most E₀ more than it was given, which is
passivity with a bounded initial storage (Willems, "Dissipative dynamical systems",
Arch. Rational Mech. Anal. 45, 1972). Without it, every push on the world waits a round
trip for the operator's energy, and the slave's reference drifts behind the master's
while it waits: at 100 ms, 20 ms jitter and 5 % loss 2 of 5 headless trials completed
with 0.1 J and 5 of 5 with 0.3 J (``bench/delay_sweep.py``).

What it costs: nothing while the network stays within what it was given; the slave's
reference lags (drifts) while it does not, and is given back when it may.
"""

from __future__ import annotations

import enum
from typing import Protocol

import numpy as np

from haptwin.control.link.energy_account import TdpaObserver
from haptwin.control.link.passivity_reference import TdpaReferencePort
from haptwin.control.link.passivity_tank import TankPort
from haptwin.errors import ConfigError, NamedChoice, StateConflict


class PassivityMode(NamedChoice, enum.Enum, parameter="passivity"):
    """Which energy accounting each side runs."""

    OFF = "off"
    TDPA = "tdpa"
    TWO_LAYER = "two-layer"


class EnergyPort(Protocol):
    """One side's energy accounting, between its law and its safety stage."""

    @property
    def outgoing(self) -> np.ndarray:
        """The cumulative energy [J], (7,), this side tells its peer about (monotone)."""

    @property
    def observed(self) -> np.ndarray:
        """This port's observed energy [J], (7,): ≥ 0 while passive."""

    @property
    def dissipated(self) -> np.ndarray:
        """Energy [J], (7,), the controller has taken out so far."""

    def shape(
        self,
        tau: np.ndarray,
        dq: np.ndarray,
        incoming: np.ndarray | None,
        peer_level: np.ndarray | None = None,
    ) -> np.ndarray:
        """The command [N·m], (7,), after the controller, from the law's ``tau``, the
        arm's ``dq``, the peer's latest ``outgoing`` (``None`` before the first) and its
        latest ``observed`` (``peer_level``; ``None``: not told)."""

    def account(self, tau: np.ndarray, dq: np.ndarray) -> None:
        """Book the command ``tau`` that left the side with the velocity ``dq``."""


class TdpaPort(TdpaObserver):
    """The energy observer and passivity controller of one arm's port, per joint
    (module docstring: Ryu et al. 2004, 2010; Artigas et al. 2011).

    Args:
        dt: tick length Δt [s].
        rate_max: the safety stage's torque-rate limit [N·m/s] (``TorqueLimits``), for the
            reserve; ``inf`` keeps none.
        allowance: E₀ [J], where the observer starts.
    """

    def __init__(self, dt: float, rate_max: float = float("inf"), allowance: float = 0.0) -> None:
        super().__init__(dt, allowance)
        if not rate_max > 0:
            raise ConfigError("passivity.rate_max", f"must be > 0, got {rate_max!r}")
        self._half_over_rate = 0.5 / rate_max
        self._last = np.zeros(7)

    def shape(
        self,
        tau: np.ndarray,
        dq: np.ndarray,
        incoming: np.ndarray | None,
        peer_level: np.ndarray | None = None,
    ) -> np.ndarray:
        del peer_level  # the observer needs only the peer's input energy
        self.receive(incoming)
        tau = np.asarray(tau, dtype=float)
        dq = np.asarray(dq, dtype=float)
        p1 = tau * dq
        reserve = self._half_over_rate * self._last * self._last * np.abs(dq)
        allowed = np.maximum(0.0, self.observed - reserve) / self.dt
        over = p1 > allowed
        if not over.any():
            return tau
        alpha = np.zeros(7)
        alpha[over] = (p1[over] - allowed[over]) / (dq[over] * dq[over])
        self._dissipated += alpha * dq * dq * self.dt
        return tau - alpha * dq

    def account(self, tau: np.ndarray, dq: np.ndarray) -> None:
        self._last = np.array(tau, dtype=float)
        self.book(self._last * np.asarray(dq, dtype=float))


#: Damping [N·m·s/rad] by which the master's tank draws energy from the operator while
#: its tank or the slave's is low (``passivity_tank``: from none at the low mark to all
#: of it at H_low). 5.0 left the slave short at 100 ms (3 of 5 with 0.1 J tanks); 20
#: completed one more seed at 500 ms (of the two that failed) at the price of more drag
#: whenever the slave runs low. What the tanks give against delay is in
#: ``bench/results/delay_transparency.json``.
MASTER_HARVEST_DAMPING = 10.0
#: H_d [J], each tank's desired (and initial) level. A fuller tank bridges more of the
#: round trip before the master's refill arrives (0.5 J: 4 of 5 complete at 200 ms) but
#: also stores more that a delayed oscillation can spend: after a shove on the held master
#: over 100 ms the arms' RMS velocity 2 s later is 0.0042 rad/s at 0.1 J, 0.0084 at 0.3 J
#: and 0.0114 at 0.5 J (``tests/sim/test_passivity_in_sim.py``).
TANK_LEVEL_J = 0.3
#: H_d [J] of the master's tank, which passes on to the slave all it holds above it. The
#: master's motors only render, and rendering to a hand that holds still costs nothing;
#: the slave's follow the master against friction and its gravity model's errors, so the
#: operator's energy is of use at the slave, not kept at the master. Torque coupling in
#: the headless task, 500 ms one way, 20 ms jitter, 5 % loss, seeds 0–4: with the
#: master's tank at ``TANK_LEVEL_J`` the master kept up to 0.17 J that the starved slave
#: lacked, and 1 of 5 completed; at 0.15 J and at 0.05 J, 3 of 5. At 0 ms the smaller
#: tank runs empty while it renders: 0.05 J cost 1.05–1.29× the torque error of
#: passivity off, 0.15 J 1.01–1.09× (``bench/delay_sweep.py``).
MASTER_TANK_LEVEL_J = 0.15


#: E₀ [J]: each TDPA port's initial allowance (its observer starts at W(0) = E₀).
TDPA_ALLOWANCE_J = TANK_LEVEL_J


#: One-way delay [s] above which joint torque coupling runs only with a passivity mode on.
#: Without one, the delayed torque loop oscillates: a shove on the held master over 100 ms
#: keeps both arms moving at 0.4 rad/s RMS (``tests/sim/test_passivity_in_sim.py``), and
#: at 200 ms the task ends on a joint velocity violation. 20 ms is a bound with margin
#: over a lab network (0.2 ms over loopback, about 1 ms over a switch) that a WAN, or a
#: loaded relay, exceeds.
TORQUE_DELAY_LIMIT_S = 0.020


class PassivityRequired(ConfigError, StateConflict):
    """Joint torque coupling over a link slower than ``TORQUE_DELAY_LIMIT_S`` with
    passivity off: in a configuration, an invalid one; as a change of the condition or
    the link, a conflict with the other (the API's 409)."""


def check_torque_delay(condition: str, delay_s: float, mode: PassivityMode | str) -> None:
    """Refuse joint torque coupling over a link of one-way ``delay_s`` [s] above
    ``TORQUE_DELAY_LIMIT_S`` with passivity off: ``PassivityRequired`` (a ``ConfigError``)
    naming ``passivity``."""
    if (
        str(condition) == "torque"
        and delay_s > TORQUE_DELAY_LIMIT_S
        and PassivityMode.parse(mode) is PassivityMode.OFF
    ):
        raise PassivityRequired(
            "passivity",
            f"joint torque coupling over a link of {delay_s * 1000:g} ms one way (above "
            f"{TORQUE_DELAY_LIMIT_S * 1000:g} ms) needs a passivity mode: set passivity = "
            '"two-layer" (or "tdpa"), or a shorter delay, or another condition',
        )


def make_port(
    mode: PassivityMode | str, dt: float, rate_max: float = float("inf"), master: bool = False
) -> EnergyPort | TdpaReferencePort | None:
    """The port of ``mode`` for ticks of ``dt`` [s] and the safety stage's torque-rate
    limit ``rate_max`` [N·m/s] (``None`` when off); ``master``: the master's (its tank
    harvests energy from the operator)."""
    mode = PassivityMode.parse(mode)
    if mode is PassivityMode.TDPA:
        if master:
            return TdpaPort(dt, rate_max, allowance=TDPA_ALLOWANCE_J)
        return TdpaReferencePort(dt, allowance=TDPA_ALLOWANCE_J)
    if mode is PassivityMode.TWO_LAYER:
        if master:
            return TankPort(
                dt,
                rate_max,
                initial=MASTER_TANK_LEVEL_J,
                harvest_damping=MASTER_HARVEST_DAMPING,
                peer_harvest_below=TANK_LEVEL_J / 2,
            )
        return TankPort(dt, rate_max, initial=TANK_LEVEL_J)
    return None
