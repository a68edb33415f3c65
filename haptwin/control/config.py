"""Typed configuration of the coupling, with the paper's values as defaults (§IV).

Every value is checked on construction; a bad one raises ``ConfigError`` naming it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.laws.master_cap import MasterCap
from haptwin.control.laws.slave_saturation import SaturationConfig
from haptwin.control.limits import TorqueLimits
from haptwin.errors import ConfigError, NamedChoice
from haptwin.ranges import Range


class Condition(NamedChoice, enum.StrEnum, parameter="condition"):
    """The paper's three feedback conditions (§V)."""

    #: Unilateral teleoperation: the master receives no torque (§IV-A).
    NONE = "none"
    #: Joint angle coupling (§IV-C, eq. 3) plus virtual forces.
    POSITION = "position"
    #: Joint torque coupling (§IV-D/E, eqs. 4-6) plus virtual forces.
    TORQUE = "torque"


def _vector(name: str, values: tuple[float, ...], *, positive: bool = True) -> None:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (7,) or not np.all(np.isfinite(arr)):
        raise ConfigError(name, f"must be 7 finite numbers, got {values!r}")
    if positive and np.any(arr < 0):
        raise ConfigError(name, f"must be non-negative, got {values!r}")


def _within(name: str, value: float, allowed: Range) -> None:
    if value not in allowed:
        raise ConfigError(name, f"must lie in {allowed}, got {value!r}")


def _scalar(name: str, value: float, low: float, high: float, *, closed_low: bool = True) -> None:
    ok = isinstance(value, int | float) and math.isfinite(value)
    ok = ok and (value >= low if closed_low else value > low) and value <= high
    if not ok:
        bracket = "[" if closed_low else "("
        raise ConfigError(name, f"must lie in {bracket}{low}, {high}], got {value!r}")


#: Largest joint gains [N·m/rad], [N·m·s/rad] a config file may set, for the coupling
#: and for the start-up hold (``control.lab_config.StartupConfig``) alike.
JOINT_KP = Range(0.0, 1000.0, unit="N·m/rad")
JOINT_KD = Range(0.0, 100.0, unit="N·m·s/rad")


@dataclass(frozen=True)
class JointGains:
    """Per-joint proportional [N·m/rad] and derivative [N·m·s/rad] gains, (7,) each."""

    kp: tuple[float, ...]
    kd: tuple[float, ...]

    def __post_init__(self) -> None:
        _vector("kp", self.kp)
        _vector("kd", self.kd)


def slave_gains() -> JointGains:
    """The slave's PD gains toward the master (§IV-A)."""
    return JointGains(kp=(240, 240, 240, 240, 100, 60, 20), kd=(20, 20, 20, 20, 12, 10, 6))


def position_coupling_gains() -> JointGains:
    """The master's joint angle coupling gains (§IV-C, eq. 3)."""
    return JointGains(kp=(120, 120, 120, 120, 20, 20, 4), kd=(7.5, 7.5, 7.5, 7.5, 2.25, 2.25, 0.75))


@dataclass(frozen=True)
class KalmanNoise:
    """Noise model of the torque filter (eqs. 4-5), per joint.

    The state per joint is [τ, τ̇] with a constant-rate model; ``process`` is the
    spectral density of the white torque acceleration [(N·m)²/s³] that spreads Q, and
    ``measurement`` the sensor variance [(N·m)²] on the diagonal of R. Estimated from a
    sample of sensor data by ``control.laws.torque_filter.calibrate``. The defaults are what
    it estimates for the simulated sensor (0.08 N·m noise on joints 1-4, 0.04 on 5-7)
    at a 20 Hz filter bandwidth.
    """

    process: tuple[float, ...] = (1600.0,) * 4 + (400.0,) * 3
    measurement: tuple[float, ...] = (0.0064,) * 4 + (0.0016,) * 3

    def __post_init__(self) -> None:
        _vector("kalman.process", self.process)
        _vector("kalman.measurement", self.measurement)
        if np.any(np.asarray(self.measurement) <= 0):
            raise ConfigError("kalman.measurement", "variances must be positive")


#: The feedback scale of each joint (above 1 the master would amplify the slave's
#: torques) and eq. 6's squash threshold [N·m], for the config file and the type alike.
K_TAU = Range(0.0, 1.0)
SQUASH_THRESHOLD_NM = Range(0.0, 10.0, unit="N·m")


@dataclass(frozen=True)
class TorqueCouplingConfig:
    """Joint torque coupling (§IV-D/E).

    Attributes:
        k_tau: feedback scale per joint (§IV-D).
        squash_threshold: |τ| [N·m] under which eq. 6 squashes cubically.
        kalman: noise model of the filter; ``calibrated`` says whether it was estimated.
    """

    k_tau: tuple[float, ...] = (0.9, 0.9, 0.45, 0.9, 0.45, 0.9, 0.9)
    squash_threshold: float = 1.0
    kalman: KalmanNoise = field(default_factory=KalmanNoise)
    calibrated: bool = False

    def __post_init__(self) -> None:
        _vector("k_tau", self.k_tau)
        if np.any(np.asarray(self.k_tau) > K_TAU.high):
            raise ConfigError("k_tau", "scales above 1 amplify the slave's torques; refused")
        _within("squash_threshold", self.squash_threshold, SQUASH_THRESHOLD_NM)


#: Default fixture gain [N]: felt clearly at the hand, of the order of the forces people
#: press and push with in this task (``sim.participant``), so it warns without taking over.
DEFAULT_FIXTURE_GAIN_N = 4.0
#: Default fixture reach [m] from an obstacle's axis: obstacle radius (0.02) plus the
#: puck's half diagonal (0.05): the field switches on just before the puck touches.
DEFAULT_FIXTURE_DISTANCE_M = 0.07
#: k of eq. 1 [N]: the console, the config file and ``FixtureConfig`` accept this range.
FIXTURE_GAIN_N = Range(0.0, 20.0, unit="N")
#: d of eq. 1 [m], likewise.
FIXTURE_DISTANCE_M = Range(0.0, 0.3, low_open=True, unit="m")


@dataclass(frozen=True)
class FixtureConfig:
    """Repulsive virtual fixtures around obstacles (§IV-B, eq. 1).

    Attributes:
        gain: k, magnitude of the repulsive force [N], in ``FIXTURE_GAIN_N``.
        distance: d, reach of each obstacle's field [m], in ``FIXTURE_DISTANCE_M``.
    """

    gain: float = DEFAULT_FIXTURE_GAIN_N
    distance: float = DEFAULT_FIXTURE_DISTANCE_M

    def __post_init__(self) -> None:
        _within("fixture.gain", self.gain, FIXTURE_GAIN_N)
        _within("fixture.distance", self.distance, FIXTURE_DISTANCE_M)


#: A channel weight: the console, the config file and ``ChannelWeights`` accept this range.
WEIGHT = Range(0.0, 1.0)


@dataclass(frozen=True)
class ChannelWeights:
    """Haptic negotiation weights of the master's two channels, each in [0, 1].

    1 renders a channel at full strength, 0 switches it off. The paper uses equal
    weights, 1 and 1: the master command is the plain sum of real and virtual torques.
    """

    real: float = 1.0
    virtual: float = 1.0

    def __post_init__(self) -> None:
        _within("weights.real", self.real, WEIGHT)
        _within("weights.virtual", self.virtual, WEIGHT)


def _stop_damping() -> tuple[float, ...]:
    return (10.0, 10.0, 10.0, 10.0, 3.0, 3.0, 1.0)


@dataclass(frozen=True)
class SafetyConfig:
    """The safety stage every command leaving a side passes.

    Attributes:
        limits: torque and torque-rate limits.
        watchdog_s: age [s] of the other side's latest packet beyond which a side stops.
        stop_damping: joint damping [N·m·s/rad], (7,), of the safe stop.
    """

    limits: TorqueLimits = field(default_factory=TorqueLimits)
    watchdog_s: float = 0.020
    stop_damping: tuple[float, ...] = field(default_factory=_stop_damping)

    def __post_init__(self) -> None:
        _scalar("safety.watchdog_s", self.watchdog_s, 0.0, 1.0, closed_low=False)
        _vector("safety.stop_damping", self.stop_damping)


@dataclass(frozen=True)
class CouplingConfig:
    """Everything the master and slave sides need.

    Attributes:
        condition: the feedback condition at start.
        weight_rate: fastest change of a channel weight [1/s] (ramp, no torque step).
        switch_time: cross-fade [s] of the real channel when the condition changes.
        master_cap: bounds on the master's rendered torque and handle force
            (``control.laws.master_cap``).
        saturation: bounds on the slave's reference: joint velocity, acceleration and
            contact force (``control.laws.slave_saturation``).
    """

    condition: Condition = Condition.TORQUE
    slave: JointGains = field(default_factory=slave_gains)
    position: JointGains = field(default_factory=position_coupling_gains)
    torque: TorqueCouplingConfig = field(default_factory=TorqueCouplingConfig)
    fixture: FixtureConfig = field(default_factory=FixtureConfig)
    weights: ChannelWeights = field(default_factory=ChannelWeights)
    weight_rate: float = 2.0
    switch_time: float = 0.5
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    master_cap: MasterCap = field(default_factory=MasterCap)
    saturation: SaturationConfig = field(default_factory=SaturationConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "condition", Condition.parse(self.condition))
        _scalar("weight_rate", self.weight_rate, 0.0, 1000.0, closed_low=False)
        _scalar("switch_time", self.switch_time, 0.0, 10.0)
