"""The align phase's walk: the slave converges slowly to the master before coupling engages.

One implementation for both runtimes: the slave's arm process in the lab
(``control.arm.arm_loop``, once its path is checked and the console confirmed it) and the
simulated twin (``sim.session``, after every reset and every trial's start). The slave's
PD reference walks from where the slave stands toward the master's joint angles at no
more than ``speed`` (``startup.AlignReference``), with the slave's joint PD gains
(§IV-A); the master holds still meanwhile. Coupling engages once the reference has
arrived and the two arms agree within ``tolerance`` on every joint (franka_ros's
ALIGN → TRACK). A master that moves away from the goal by more than ``tolerance``
meanwhile, or a walk that has not converged within ``timeout_s``, fails the phase: the
arms stop and only a reset aligns again.
"""

from __future__ import annotations

import enum

import numpy as np

from haptwin.control.arm.startup import AlignReference, hold_torque


class AlignStatus(enum.Enum):
    """Where the walk stands after a step."""

    WALKING = "walking"
    ALIGNED = "aligned"  # coupling may engage
    FAILED = "failed"  # ``AlignWalk.reason`` says why


class AlignWalk:
    """The slave's walk to the master's pose ``goal`` [rad], (7,).

    Args:
        q_start: the slave's joint angles when the walk begins [rad], (7,).
        goal: the master's joint angles the walk heads for [rad], (7,).
        speed: fastest joint speed of the reference [rad/s].
        tolerance: largest joint difference [rad] at which coupling engages, and the
            largest the master may move from ``goal`` meanwhile.
        kp, kd: the slave's joint PD gains [N·m/rad], [N·m·s/rad], (7,).
        timeout_s: longest the walk may take [s].
    """

    def __init__(
        self,
        q_start: np.ndarray,
        goal: np.ndarray,
        speed: float,
        tolerance: float,
        kp: np.ndarray,
        kd: np.ndarray,
        timeout_s: float,
    ) -> None:
        self.reference = AlignReference(q_start, speed)
        self.goal = np.array(goal, dtype=float)
        self.tolerance = float(tolerance)
        self.kp, self.kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
        self.timeout_s = float(timeout_s)
        #: Seconds the walk has run.
        self.elapsed = 0.0
        self.status = AlignStatus.WALKING
        #: Why the walk failed, empty otherwise.
        self.reason = ""

    def step(
        self, q: np.ndarray, dq: np.ndarray, q_master: np.ndarray, dt: float, stopped: bool = False
    ) -> np.ndarray:
        """The slave's torque [N·m], (7,), gravity excluded, for one tick of ``dt`` [s].

        ``q``, ``dq``: the slave's measured joint angles and speeds; ``q_master``: the
        master's. While ``stopped`` (a latched stop) the reference stays where it is.
        Updates ``status``.
        """
        if self.status is AlignStatus.WALKING and not stopped:
            moved = float(np.max(np.abs(np.asarray(q_master) - self.goal)))
            if moved > self.tolerance:
                self._fail(
                    f"the master moved {moved:.3f} rad while the slave aligned to it; reset to "
                    "align again"
                )
        ref = self.reference
        walking = self.status is AlignStatus.WALKING and not stopped
        q_ref = ref.step(self.goal, dt) if walking else ref.q
        dq_ref = ref.dq if walking else np.zeros(7)
        tau = hold_torque(q, dq, q_ref, dq_ref, self.kp, self.kd)
        if not walking:
            return tau
        self.elapsed += max(dt, 0.0)
        gap = float(np.max(np.abs(np.asarray(q) - np.asarray(q_master))))
        if ref.reached(self.goal) and gap < self.tolerance:
            self.status = AlignStatus.ALIGNED
        elif self.elapsed > self.timeout_s:
            self._fail(f"alignment did not converge (gap {gap:.3f} rad)")
        return tau

    def _fail(self, reason: str) -> None:
        self.status = AlignStatus.FAILED
        self.reason = reason
