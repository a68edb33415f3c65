"""The pieces of a real arm's start-up: the move to the neutral pose and the align phase.

Both arms move to the neutral pose along a minimum-jerk joint trajectory tracked by a
joint PD (gravity is the robot's job). Then the slave converges slowly to the master:
its PD reference walks from where it stands toward the master's joint angles at no more
than ``align_speed``, while the master holds still, and coupling engages only once the
two agree within ``align_tolerance`` (franka_ros's ALIGN → TRACK).
"""

from __future__ import annotations

import numpy as np

from haptwin.errors import ConfigError

#: Peak speed of a minimum-jerk profile relative to its mean speed.
_MIN_JERK_PEAK = 1.875
#: Shortest move to the neutral pose [s].
MIN_MOVE_S = 1.0


def hold_torque(
    q: np.ndarray,
    dq: np.ndarray,
    q_ref: np.ndarray,
    dq_ref: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
) -> np.ndarray:
    """Joint PD toward a reference [N·m], (7,), gravity excluded.

    .. math:: \\tau = K_p (q_{ref} - q) + K_d (\\dot q_{ref} - \\dot q)
    """
    return kp * (q_ref - q) + kd * (dq_ref - dq)


class JointMove:
    """A minimum-jerk joint trajectory from ``q_start`` to ``q_goal`` [rad], (7,).

    Its duration makes the fastest joint peak at ``speed`` [rad/s] (at least
    ``MIN_MOVE_S``). Times are seconds since the move started.
    """

    def __init__(self, q_start: np.ndarray, q_goal: np.ndarray, speed: float) -> None:
        q_start = np.asarray(q_start, dtype=float)
        q_goal = np.asarray(q_goal, dtype=float)
        if q_start.shape != (7,) or q_goal.shape != (7,):
            raise ConfigError("joint_move", "start and goal must be (7,) joint angles")
        if not (np.all(np.isfinite(q_start)) and np.all(np.isfinite(q_goal))):
            raise ConfigError("joint_move", "start and goal must be finite")
        if not speed > 0:
            raise ConfigError("joint_move.speed", f"must be positive, got {speed}")
        self.q_start = q_start
        self.q_goal = q_goal
        distance = float(np.max(np.abs(q_goal - q_start)))
        #: Duration [s].
        self.duration = max(MIN_MOVE_S, _MIN_JERK_PEAK * distance / speed)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref [rad], dq_ref [rad/s]) at ``t`` [s] after the start; the goal after the end.

        .. math:: s(\\tau) = 10\\tau^3 - 15\\tau^4 + 6\\tau^5, \\quad \\tau = t / T
        """
        tau = min(max(t / self.duration, 0.0), 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / self.duration
        delta = self.q_goal - self.q_start
        return self.q_start + s * delta, ds * delta

    def done(self, t: float) -> bool:
        return t >= self.duration


class AlignReference:
    """The slave's reference during ALIGN: walks toward the master at ≤ ``speed`` [rad/s].

    Args:
        q_start: the slave's joint angles when ALIGN began [rad], (7,).
        speed: fastest joint speed of the reference [rad/s].
    """

    def __init__(self, q_start: np.ndarray, speed: float) -> None:
        if not speed > 0:
            raise ConfigError("align_speed", f"must be positive, got {speed}")
        self.q = np.asarray(q_start, dtype=float).copy()
        self.speed = speed
        self.dq = np.zeros(7)

    def step(self, q_master: np.ndarray, dt: float) -> np.ndarray:
        """Advance by ``dt`` [s] toward ``q_master`` [rad], (7,); the new reference."""
        step = self.speed * max(dt, 0.0)
        delta = np.clip(np.asarray(q_master) - self.q, -step, step)
        self.q = self.q + delta
        self.dq = delta / dt if dt > 0 else np.zeros(7)
        return self.q

    def reached(self, q_master: np.ndarray) -> bool:
        """True once the reference has arrived at ``q_master``."""
        return bool(np.all(self.q == np.asarray(q_master)))
