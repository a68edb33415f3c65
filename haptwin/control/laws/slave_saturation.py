"""The slave's reference under saturation: joint velocity, joint acceleration, contact force.

The slave tracks the master's joints with the paper's PD (§IV-A): its reference is the
master's (q_m, q̇_m) from the latest packet. franka_ros's teleoperation example
(``teleop_joint_pd_example_controller``) bounds its follower's reference instead of
passing the leader's through: its velocity to ``dq_max`` and its change to ``ddq_max``,
both ramped down when the follower lags far behind. haptwin does the same whenever the
master's reference would break a bound, and passes the master's reference through
unchanged otherwise (so the paper's law runs as it reads while nothing saturates):

- **Within the bounds**: q_ref = q_m, q̇_ref = q̇_m, as long as |q̇_m| ≤ q̇_max and the
  master's velocity changed by at most q̈_max · h since its previous packet (h its time
  step, so a packet the link repeats or loses does not count as an acceleration).
- **Saturated** (from the first breach until the reference has caught up within
  ``CATCH_UP`` rad and its velocity within a tick's acceleration): franka_ros's drift
  compensated velocity, saturated and rate limited (``saturate_and_limit``), integrated:

  .. math:: \\dot q_u = \\dot q_m + K_{dq} (q_m - q_{ref}), \\qquad
            \\dot q_{ref} \\leftarrow \\mathrm{clip}(\\dot q_{ref} +
            \\mathrm{clip}(\\dot q_u - \\dot q_{ref}, \\pm \\ddot q_{max} \\Delta t),
            \\pm \\dot q_{max}), \\qquad q_{ref} \\leftarrow q_{ref} + \\dot q_{ref} \\Delta t

  with q̇_max and q̈_max ramped by the deviation |q_ref − q_m| (``ramp``).
- **Contact**: the force the world exerts on the slave's end effector, from its measured
  external torque τ_ext = τ_J − g(q) read through the Jacobian (least squares, as the
  master cap reads a handle force: ``master_cap.handle_force``), beyond
  ``contact_force_max`` makes the slave yield: the reference is drawn toward where the
  slave stands by f_max / ‖f‖, so its PD pushes no harder than the limit allows

  .. math:: q_{ref} \\leftarrow q + \\frac{f_{max}}{\\|f\\|} (q_{ref} - q), \\qquad
            \\dot q_{ref} \\leftarrow \\frac{f_{max}}{\\|f\\|} \\dot q_{ref}

  and it then catches up with the master within the velocity and acceleration bounds.

Defaults are franka_ros's follower (``franka_example_controllers/config/
franka_example_controllers.yaml``, ``teleop_joint_pd_example_controller``): ``dq_max``
0.8–2.0 rad/s (2.5 at the wrist), ``ddq_max`` 0.8–6.0 rad/s² (10–20 at the wrist), drift
gain 4.3 1/s, ramp shift 0.25 rad and steepness 20. franka_ros's 5 N follower contact
threshold only scales its leader's force feedback; haptwin's contact limit is a yield,
at 30 N: under the 40 N of the robots' own Cartesian reflex (``CollisionConfig``
``force_upper``, franka_ros's teleop reflex setting), so the slave gives way before its
robot stops it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.laws.compiled import kernels
from haptwin.control.laws.master_cap import _REGULARISATION
from haptwin.errors import ConfigError

#: Largest gap [rad] between the saturated reference and the master's at which the
#: reference takes the master's again.
CATCH_UP = 1e-3


class Saturation(enum.IntFlag):
    """What bounded the slave's reference this tick (``saturation_s`` telemetry bits)."""

    NONE = 0
    VELOCITY = 1
    ACCELERATION = 2
    CONTACT = 4


def _check(name: str, values: tuple[float, ...], n: int = 7) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ConfigError(name, f"must be {n} positive finite numbers, got {values!r}")
    return arr


@dataclass(frozen=True)
class SaturationConfig:
    """The slave's bounds (defaults: franka_ros's follower; the contact limit: haptwin's).

    Attributes:
        dq_max_lower, dq_max_upper: joint velocity bound [rad/s], (7,), far from and near
            the master.
        ddq_max_lower, ddq_max_upper: joint acceleration bound [rad/s²], (7,), likewise.
        drift_gain: K_dq [1/s], (7,), pull of the saturated reference toward the master.
        ramp_shift: deviation [rad] halfway between the upper and the lower bounds.
        ramp_increase: steepness [1/rad] of that change.
        contact_force_max: force [N] at the end effector beyond which the slave yields.
    """

    dq_max_lower: tuple[float, ...] = (0.8, 0.8, 0.8, 0.8, 2.5, 2.5, 2.5)
    dq_max_upper: tuple[float, ...] = (2.0, 2.0, 2.0, 2.0, 2.5, 2.5, 2.5)
    ddq_max_lower: tuple[float, ...] = (0.8, 0.8, 0.8, 0.8, 10.0, 10.0, 10.0)
    ddq_max_upper: tuple[float, ...] = (6.0, 6.0, 6.0, 6.0, 15.0, 20.0, 20.0)
    drift_gain: tuple[float, ...] = (4.3,) * 7
    ramp_shift: float = 0.25
    ramp_increase: float = 20.0
    contact_force_max: float = 30.0

    def __post_init__(self) -> None:
        for name in (
            "dq_max_lower",
            "dq_max_upper",
            "ddq_max_lower",
            "ddq_max_upper",
            "drift_gain",
        ):
            _check(f"saturation.{name}", getattr(self, name))
        for name in ("ramp_shift", "ramp_increase", "contact_force_max"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ConfigError(f"saturation.{name}", f"must be positive, got {value!r}")
        if np.any(np.asarray(self.dq_max_lower) > np.asarray(self.dq_max_upper)) or np.any(
            np.asarray(self.ddq_max_lower) > np.asarray(self.ddq_max_upper)
        ):
            raise ConfigError("saturation", "each lower bound must not exceed its upper one")


def ramp(x: np.ndarray, lower: np.ndarray, upper: np.ndarray, shift: float, k: float):
    """franka_ros's ``rampParameter``: ``upper`` for small ``x``, ``lower`` for large.

    .. math:: r(x) = \\tfrac12 \\left(u + l - (u - l) \\tanh(k (x - s))\\right)
    """
    return 0.5 * (upper + lower - (upper - lower) * np.tanh(k * (x - shift)))


def saturate_and_limit(
    x: np.ndarray, x_last: np.ndarray, x_max: np.ndarray, dx_max: np.ndarray, dt: float
) -> np.ndarray:
    """franka_ros's ``saturateAndLimit``: move from ``x_last`` toward ``x`` by at most
    ``dx_max · dt``, then clip to ±``x_max`` (all (7,))."""
    step = dx_max * dt
    return np.clip(x_last + np.clip(x - x_last, -step, step), -x_max, x_max)


def bounds_reference(
    q_ref: np.ndarray,
    q_master: np.ndarray,
    dq_master: np.ndarray,
    packet_dq: np.ndarray,
    h: float,
    new: bool,
    config: SaturationConfig,
) -> tuple[np.ndarray, np.ndarray, int]:
    """(q̇_max, q̈_max, breach bits) of one tick, in numpy: the law as it reads.

    The bounds are ``ramp``ed by the deviation |q_ref − q_m|; the bits say whether the
    master's reference breaks them (``Saturation.VELOCITY``: some |q̇_m| > q̇_max;
    ``Saturation.ACCELERATION``: on a new packet, some |q̇_m − q̇_m,prev| > q̈_max · h).
    ``SlaveReference`` runs its compiled twin, ``kernels.slave_bounds``, which equals
    this (``tests/control/test_kernels.py``).
    """
    c = config
    deviation = np.abs(q_ref - q_master)
    dq_max, ddq_max = (
        ramp(deviation, np.asarray(low), np.asarray(high), c.ramp_shift, c.ramp_increase)
        for low, high in ((c.dq_max_lower, c.dq_max_upper), (c.ddq_max_lower, c.ddq_max_upper))
    )
    bits = Saturation.NONE
    if np.any(np.abs(dq_master) > dq_max):
        bits |= Saturation.VELOCITY
    if new and np.any(np.abs(dq_master - packet_dq) > ddq_max * h):
        bits |= Saturation.ACCELERATION
    return dq_max, ddq_max, int(bits)


@dataclass
class SlaveReference:
    """The slave's saturated reference, one ``step`` per tick.

    Args:
        config: the bounds.
        dt: tick length [s].
    """

    config: SaturationConfig = field(default_factory=SaturationConfig)
    dt: float = 0.001

    def __post_init__(self) -> None:
        c = self.config
        self._dq_lo, self._dq_hi = np.asarray(c.dq_max_lower), np.asarray(c.dq_max_upper)
        self._ddq_lo, self._ddq_hi = np.asarray(c.ddq_max_lower), np.asarray(c.ddq_max_upper)
        self._gain = np.asarray(c.drift_gain)
        self._bounds = np.zeros((2, 7))
        self._limits = np.array([self._dq_lo, self._dq_hi, self._ddq_lo, self._ddq_hi])
        kernels()  # loaded before any tick (``control.laws.compiled``)
        #: Steps at which something bounded the reference, since construction.
        self.count = 0
        self.reset()

    def reset(self) -> None:
        """Start again from the next packet (coupling engages anew)."""
        self.q: np.ndarray | None = None
        self.dq = np.zeros(7)
        self.saturated = False
        self._packet_time: float | None = None
        self._packet_dq = np.zeros(7)
        #: What bounded the reference at the last step.
        self.flags = Saturation.NONE
        #: The contact force [N] read at the last step.
        self.contact_force = 0.0

    def step(
        self,
        q: np.ndarray,
        q_master: np.ndarray,
        dq_master: np.ndarray,
        packet_time: float,
        tau_ext: np.ndarray,
        jacobian: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref [rad], dq_ref [rad/s]), (7,) each, for this tick.

        Args:
            q: the slave's joint angles [rad], (7,).
            q_master, dq_master: the master's, from the latest packet [rad], [rad/s].
            packet_time: that packet's time [s] (a repeated packet has the same).
            tau_ext: the slave's external torque τ_J − g(q) [N·m], (7,).
            jacobian: the slave's end-effector Jacobian (6, 7), rows [linear; angular].
        """
        c, dt = self.config, self.dt
        flags = 0
        new = packet_time != self._packet_time
        if self.q is None:
            self.q, self.dq = np.array(q_master, dtype=float), np.array(dq_master, dtype=float)
            self._packet_dq = self.dq.copy()
        h = dt if self._packet_time is None or not new else max(packet_time - self._packet_time, dt)
        if new:
            self._packet_time = packet_time
        breach = kernels().slave_bounds(
            self._bounds, h, new, self.q, q_master, dq_master, self._packet_dq, self._limits,
            c.ramp_shift, c.ramp_increase,
        )  # fmt: skip
        dq_max, ddq_max = self._bounds[0], self._bounds[1]
        if not self.saturated:
            if breach:
                self.saturated = True
                flags |= breach
            else:
                self.q[:], self.dq[:] = q_master, dq_master
        if new:
            self._packet_dq[:] = dq_master
        if self.saturated:
            wanted = dq_master + self._gain * (q_master - self.q)
            rated = np.clip(wanted, self.dq - ddq_max * dt, self.dq + ddq_max * dt)
            limited = np.clip(rated, -dq_max, dq_max)
            if np.any(rated != wanted):
                flags |= Saturation.ACCELERATION
            if np.any(limited != rated):
                flags |= Saturation.VELOCITY
            self.dq = limited
            self.q = self.q + limited * dt
            caught_up = np.all(np.abs(self.q - q_master) < CATCH_UP)
            if caught_up and np.all(np.abs(self.dq - dq_master) <= ddq_max * dt):
                self.saturated = False
        force = kernels().handle_force_norm(tau_ext, jacobian, _REGULARISATION)
        self.contact_force = force if math.isfinite(force) else 0.0
        if self.contact_force > c.contact_force_max:
            scale = c.contact_force_max / self.contact_force
            self.q = q + scale * (self.q - q)
            self.dq = scale * self.dq
            self.saturated = True
            flags |= Saturation.CONTACT
        self.flags = Saturation(flags) if flags else Saturation.NONE
        if flags:
            self.count += 1
        return self.q, self.dq
