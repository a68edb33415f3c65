"""The safety stage every command passes before it leaves a side.

In order, per tick:

1. **Watchdog**: the other side's latest packet older than ``watchdog_s`` latches
   ``stale_packet``. Before the first packet a side holds (damped), without latching.
2. **Finite check**: a non-finite command latches ``non_finite``; it is never passed on.
3. **Stop**: with any fault latched (or the e-stop), the target becomes a damped stop,
   ``-D ∘ q̇`` (zero when q̇ itself is not finite), until ``reset()``.
4. **Clamp and rate limit** to Franka's 87/87/87/87/12/12/12 N·m and to 1000 − 1e-3
   N·m/s (libfranka's ``kMaxTorqueRate`` margin) from the command the robot last
   received, which it reports as ``tau_J_d`` (as ``saturateTorqueRate`` and libfranka's
   ``limitRate`` do), or from the previous output when no ``tau_J_d`` is given or it is
   not finite: commands ramp, never step, also into and out of a stop. The robot checks
   each command against the last one it received; a packet lost on the way (during a
   stop ramp, say) leaves ``tau_J_d`` a tick behind our previous output, and limiting
   from our own output would then send it a step of two ticks' worth, which it answers
   with a reflex.

Real arms also guard the joint positions (``check_joints``, called by the arm's loop
each tick with the limits of the robot it drives, ``limits.JointLimits``): a joint
within ``JOINT_MARGIN`` of its limit and still moving toward it latches ``arm_fault``,
so the arm comes to a damped stop before the robot's own
``joint_position_limits_violation`` reflex brakes it hard.

The output is finite, within the limits and within the rate bound of its reference
(``tau_J_d``, or the previous output) for any input, including NaN and infinities;
nothing here raises.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from haptwin.control.config import SafetyConfig
from haptwin.control.finite import all_finite
from haptwin.control.laws.compiled import kernels
from haptwin.control.limits import JointLimits, clamp_and_rate_limit

#: Bound [rad/s] on the velocity the damped stop acts on.
_DQ_SANE = 10.0
#: Distance [rad] from a joint position limit at which a joint moving toward it stops.
JOINT_MARGIN = 0.05
#: Speed [rad/s] toward a limit below which a joint near it counts as at rest (noise).
_TOWARD_LIMIT = 0.01


class Fault(enum.StrEnum):
    """Latched reasons for a safe stop."""

    ESTOP = "estop"
    NON_FINITE = "non_finite"
    STALE_PACKET = "stale_packet"
    #: The loop missed its deadlines repeatedly (set by the loop, not by this stage).
    OVERRUN = "overrun"
    #: The console stopped answering (set by the control process).
    SERVER_LOST = "server_lost"
    #: Real arms: the robot reports an error, a mode other than torque control, or too
    #: low a command success rate (set by the arm process's watch).
    ARM_FAULT = "arm_fault"
    #: Real arms: the other arm's process stopped safely, so this one stops too.
    PEER_FAULT = "peer_fault"
    #: Real arms: the start-up sequence failed (neutral pose not reached, alignment
    #: timed out).
    STARTUP = "startup"
    #: Joint torque coupling without passivity over a link measured slower than
    #: ``passivity.TORQUE_DELAY_LIMIT_S`` one way (set by the arm loop).
    LINK_DELAY = "link_delay"
    #: Real arms: the Franka Hand dropped the peg (or stopped answering); the trial aborts.
    GRASP_LOST = "grasp_lost"


class SafetyStage:
    """Stateful last stage of one side's command path.

    Args:
        config: limits, watchdog age and stop damping.
        dt: tick length [s].
    """

    def __init__(self, config: SafetyConfig, dt: float) -> None:
        kernels()  # loaded before any tick (``control.laws.compiled``)
        self.config = config
        self.dt = dt
        self._damping = np.asarray(config.stop_damping, dtype=float)
        self._tau_max = config.limits.tau_max_array
        self._tau_min = config.limits.tau_min_array
        self._step = config.limits.safe_step(dt)
        self._last = np.zeros(7)
        self._faults: list[Fault] = []
        self._fault_names: tuple[Fault, ...] = ()  # ``faults``, rebuilt only on a change
        #: True while the side has not yet received a packet from the other side.
        self.waiting = True
        #: The joint position limits of the robot this stage drives (``None``: unchecked).
        self.joint_limits: JointLimits | None = None
        self._near_lo = self._near_hi = np.zeros(7)

    @property
    def faults(self) -> tuple[Fault, ...]:
        """Latched faults, oldest first; empty when commands pass."""
        return self._fault_names

    @property
    def stopped(self) -> bool:
        """True while the output is a safe stop (a latched fault, or no packet yet)."""
        return bool(self._faults) or self.waiting

    @property
    def last(self) -> np.ndarray:
        """The previous output [N·m], (7,)."""
        return self._last.copy()

    def latch(self, fault: Fault) -> None:
        """Latch ``fault`` (idempotent)."""
        if fault not in self._faults:
            self._faults.append(fault)
            self._fault_names = tuple(self._faults)

    def estop(self) -> None:
        """Latch the e-stop: damped stop until ``reset()``."""
        self.latch(Fault.ESTOP)

    def reset(self) -> None:
        """Clear every latched fault; the output ramps from where it is."""
        self._faults.clear()
        self._fault_names = ()

    def set_joint_limits(self, limits: JointLimits, margin: float = JOINT_MARGIN) -> None:
        """Guard the joint positions with ``limits`` (the driven robot's), ``margin`` [rad]."""
        self.joint_limits = limits
        self._margin = margin
        self._near_lo = limits.lower_array + margin
        self._near_hi = limits.upper_array - margin

    def check_joints(self, q: np.ndarray, dq: np.ndarray) -> str:
        """Latch ``arm_fault`` when a joint is within the margin of its limit and moving
        further toward it (or past it, or not finite); the reason, empty when all is well.

        A joint that stands near a limit at rest, or moves away from it, passes: the
        start-up's move may begin there and leave.
        """
        if self.joint_limits is None:
            return ""
        if kernels().inside(q, self._near_lo, self._near_hi):  # every joint clear: the rule
            return ""
        low = q < self._near_lo
        high = q > self._near_hi
        if not (low.any() or high.any() or not all_finite(q)):
            return ""
        toward = (low & (dq < -_TOWARD_LIMIT)) | (high & (dq > _TOWARD_LIMIT))
        beyond = (q < self.joint_limits.lower_array) | (q > self.joint_limits.upper_array)
        bad = toward | beyond | ~np.isfinite(q)
        if not bad.any():
            return ""
        masked = np.where(bad, q, 0.5 * (self._near_lo + self._near_hi))
        self.latch(Fault.ARM_FAULT)
        reason = self.joint_limits.outside(masked, self._margin)
        return reason if (beyond.any() or not all_finite(q)) else f"{reason} and moving toward it"

    def apply(
        self,
        tau: np.ndarray,
        dq: np.ndarray,
        packet_age: float | None,
        tau_J_d: np.ndarray | None = None,
    ) -> np.ndarray:
        """The command [N·m], (7,), that may leave the side this tick.

        Args:
            tau: desired torque [N·m], (7,), possibly non-finite.
            dq: the side's measured joint velocities [rad/s], (7,), for the damped stop.
            packet_age: age [s] of the other side's latest packet, ``None`` if none yet.
            tau_J_d: the command the robot last received [N·m], (7,) (``ArmState.tau_J_d``),
                the reference of the rate limit; ``None`` rate-limits from the previous output.
        """
        if packet_age is None:
            self.waiting = True
        else:
            self.waiting = False
            if not (math.isfinite(packet_age) and packet_age <= self.config.watchdog_s):
                self.latch(Fault.STALE_PACKET)
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (7,) or not all_finite(tau):
            self.latch(Fault.NON_FINITE)
        if self._faults or self.waiting:
            dq = np.asarray(dq, dtype=float)
            if dq.shape == (7,) and all_finite(dq):
                # Joints move at most ~2.6 rad/s; a larger reading is a sensor fault.
                target = -self._damping * np.clip(dq, -_DQ_SANE, _DQ_SANE)
            else:
                target = np.zeros(7)
        else:
            target = tau
        reference = self._last
        if tau_J_d is not None:
            received = np.asarray(tau_J_d, dtype=float)
            if received.shape == (7,) and all_finite(received):
                reference = np.minimum(np.maximum(received, self._tau_min), self._tau_max)
        self._last = clamp_and_rate_limit(
            target, reference, self._tau_max, self._step, self._tau_min
        )
        return self._last
