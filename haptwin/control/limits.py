"""Franka's torque interface limits, and the clamp + rate limit every command obeys."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.laws.compiled import kernels
from haptwin.errors import ConfigError

#: Margin [N·m/s] kept under the robot's torque rate limit, as libfranka's ``kLimitEps``
#: (its ``limitRate`` bounds torques at ``kMaxTorqueRate`` = 1000 − 1e-3 N·m/s): a command
#: exactly at the limit may read as past it after the robot's own rounding.
RATE_MARGIN = 1e-3


def _franka_tau_max() -> tuple[float, ...]:
    return (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


def _frozen(values) -> np.ndarray:
    """``values`` as a read-only float64 array (a cached bound no caller may change)."""
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class TorqueLimits:
    """Per-joint torque bound and torque rate bound.

    Attributes:
        tau_max: symmetric torque limit per joint [N·m], (7,). Franka: 87/87/87/87/12/12/12.
        rate_max: torque rate limit [N·m/s]; libfranka's ``kMaxTorqueRate`` is 1000,
            i.e. 1 N·m per 1 ms tick.
    """

    tau_max: tuple[float, ...] = field(default_factory=_franka_tau_max)
    rate_max: float = 1000.0

    def __post_init__(self) -> None:
        tau = np.asarray(self.tau_max, dtype=float)
        if tau.shape != (7,) or not np.all(np.isfinite(tau)) or np.any(tau <= 0):
            raise ConfigError(
                "tau_max", f"must be 7 positive finite torques in N·m, got {self.tau_max}"
            )
        if not (np.isfinite(self.rate_max) and self.rate_max > 0):
            raise ConfigError(
                "rate_max", f"must be a positive finite rate in N·m/s, got {self.rate_max}"
            )

    @functools.cached_property
    def tau_max_array(self) -> np.ndarray:
        """``tau_max`` as a read-only float64 array [N·m], (7,)."""
        return _frozen(self.tau_max)

    @functools.cached_property
    def tau_min_array(self) -> np.ndarray:
        """``-tau_max`` as a read-only float64 array [N·m], (7,) (the clamp's lower bound)."""
        return _frozen(-self.tau_max_array)

    def max_step(self, dt: float) -> float:
        """Largest torque change [N·m] allowed in one tick of ``dt`` [s]."""
        return self.rate_max * dt

    def safe_step(self, dt: float) -> float:
        """Largest change [N·m] haptwin commands in one tick of ``dt`` [s]: the rate limit
        less ``RATE_MARGIN`` (0.999999 N·m at 1 kHz with Franka's 1000 N·m/s)."""
        return max(self.rate_max - RATE_MARGIN, 0.5 * self.rate_max) * dt


#: A joint vector [N·m], (7,): an array, or anything ``np.asarray`` makes one of.
Vector = np.ndarray | tuple[float, ...]


def clamp_and_rate_limit_reference(
    tau: np.ndarray,
    tau_last: np.ndarray,
    tau_max: np.ndarray,
    max_step: float,
    tau_min: np.ndarray | None = None,
) -> np.ndarray:
    """Clamp ``tau`` to ±``tau_max``, then move at most ``max_step`` from ``tau_last``
    (in numpy: the law as it reads; ``clamp_and_rate_limit`` runs its compiled twin).

    As libfranka's ``limitRate`` and franka_ros's ``saturateTorqueRate``: the change
    from the last command is bounded after the magnitude clamp, so a command within the
    limits is reached in a ramp of ``max_step`` per tick (``TorqueLimits.max_step(dt)``,
    1 N·m at 1 kHz). ``tau_last`` must itself be within the limits; then the result
    always is.

    Args:
        tau: desired torque [N·m], (7,), finite.
        tau_last: torque commanded on the previous tick [N·m], (7,).
        tau_max: symmetric limit [N·m], (7,) (``TorqueLimits.tau_max_array``).
        max_step: largest change per tick [N·m].
        tau_min: ``-tau_max`` if the caller keeps it (``TorqueLimits.tau_min_array``),
            which saves a negation per tick.
    """
    out = np.minimum(tau, tau_max)
    np.maximum(out, -tau_max if tau_min is None else tau_min, out=out)
    np.minimum(out, tau_last + max_step, out=out)
    np.maximum(out, tau_last - max_step, out=out)
    return out


def clamp_and_rate_limit(
    tau: Vector, tau_last: Vector, tau_max: Vector, max_step: float, tau_min: Vector | None = None
) -> np.ndarray:
    """``clamp_and_rate_limit_reference`` (same arguments, same result, a new array),
    through its compiled twin ``kernels.clamp_and_rate_limit`` for (7,) float vectors."""
    tau = np.asarray(tau, dtype=float)
    last = np.asarray(tau_last, dtype=float)
    top = np.asarray(tau_max, dtype=float)
    low = -top if tau_min is None else np.asarray(tau_min, dtype=float)
    if tau.ndim == 1 and tau.shape == last.shape == top.shape == low.shape:
        return kernels().clamp_and_rate_limit(tau, last, top, float(max_step), low)
    return clamp_and_rate_limit_reference(tau, tau_last, tau_max, max_step, tau_min)


# -- joint position limits, per robot type ---------------------------------------------
# Franka's "Robot and interface specifications", sections "Limits for Panda" and "Limits
# for Franka Research 3" (https://frankaemika.github.io/docs/control_parameters.html; the
# newer https://frankarobotics.github.io/docs/robot_specifications.html has the same
# values). q_min < q_c < q_max is a necessary condition: past it the robot stops with
# ``joint_position_limits_violation``. The Panda's values are also its URDF's.

#: (q_min, q_max) [rad], (7,) each, by ``lab_config.ROBOT_TYPES`` name.
JOINT_POSITION_LIMITS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "panda": (
        (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
        (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    ),
    "fr3": (
        (-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
        (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159),
    ),
}


# A simulated arm (``sim.lab_arm``) is a Panda from its URDF.
JOINT_POSITION_LIMITS["sim"] = JOINT_POSITION_LIMITS["panda"]
_ROBOT_NAMES = {"panda": "Panda", "fr3": "FR3", "sim": "simulated Panda"}


@dataclass(frozen=True)
class JointLimits:
    """One robot type's joint position limits [rad], (7,) each.

    Attributes:
        robot: the robot type (``"panda"``, ``"fr3"``).
        lower, upper: q_min, q_max [rad].
    """

    robot: str
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @classmethod
    def of(cls, robot: str) -> JointLimits:
        """The limits of robot type ``robot``; ``ConfigError`` for an unknown one."""
        if robot not in JOINT_POSITION_LIMITS:
            raise ConfigError(
                "robot",
                f"no joint limits for robot {robot!r}; known: {sorted(JOINT_POSITION_LIMITS)}",
            )
        lower, upper = JOINT_POSITION_LIMITS[robot]
        return cls(robot, lower, upper)

    @functools.cached_property
    def lower_array(self) -> np.ndarray:
        return _frozen(self.lower)

    @functools.cached_property
    def upper_array(self) -> np.ndarray:
        return _frozen(self.upper)

    def outside(self, q: np.ndarray, margin: float = 0.0) -> str:
        """Why ``q`` [rad], (7,), is not at least ``margin`` [rad] inside the limits, naming
        the first joint that is not; empty when all are."""
        q = np.asarray(q, dtype=float)
        name = _ROBOT_NAMES.get(self.robot, self.robot)
        for j in range(7):
            lo, hi = self.lower[j], self.upper[j]
            value = float(q[j])
            if lo + margin <= value <= hi - margin:
                continue
            edge = lo if value - lo < hi - value else hi
            if not lo <= value <= hi:
                return f"joint {j + 1} at {value:.4f} rad is past the {name}'s limit {edge:.4f} rad"
            return (
                f"joint {j + 1} at {value:.4f} rad is within {margin:.3f} rad of the {name}'s "
                f"limit {edge:.4f} rad"
            )
        return ""

    def check_pose(self, q: np.ndarray, margin: float, what: str) -> None:
        """Raise ``ConfigError`` naming ``what`` and the joint when ``q`` [rad] is not
        ``margin`` [rad] inside the limits."""
        outside = self.outside(q, margin)
        if outside:
            raise ConfigError(what, outside)

    def apply_to(self, model) -> None:
        """Make ``model`` (an ``ArmModel``) use these limits: its IK and the start-up's
        checks then keep to the robot it stands for, not to the Panda URDF's."""
        model.q_lower = self.lower_array.copy()
        model.q_upper = self.upper_array.copy()
