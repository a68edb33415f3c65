"""The pieces of a real arm's start-up: the move to the neutral pose and the align phase.

The master moves to the neutral pose along a minimum-jerk joint trajectory tracked by a
joint PD (gravity is the robot's job). The slave, whose peg ends inside the start hole,
moves the same way to a pose above the hole, then straight down into it
(``VerticalDescent``); ``control.arm.path_check`` checks its joint paths against the table,
the blocks and the obstacles before they run. Then the slave converges slowly to the master:
its PD reference walks from where it stands toward the master's joint angles at no more
than ``align_speed``, while the master holds still, and coupling engages only once the
two agree within ``align_tolerance`` (franka_ros's ALIGN → TRACK).
"""

from __future__ import annotations

import numpy as np

from haptwin.control.laws.min_jerk import MIN_JERK_PEAK, min_jerk_progress
from haptwin.errors import ConfigError

#: Peak speed of a minimum-jerk profile relative to its mean speed.
#: Shortest move to the neutral pose [s].
MIN_MOVE_S = 1.0
#: Largest distance [m] of the descent's IK points (and of the arm between two) from its line.
POSITION_TOL = 1e-3
#: Largest joint change [rad] between two neighbouring IK points of the descent.
MAX_JOINT_JUMP = 0.1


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

    def __init__(
        self,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        speed: float,
        min_duration: float = MIN_MOVE_S,
    ) -> None:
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
        self.duration = max(MIN_MOVE_S, min_duration, MIN_JERK_PEAK * distance / speed)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref [rad], dq_ref [rad/s]) at ``t`` [s] after the start; the goal after the end.

        .. math:: s(\\tau) = 10\\tau^3 - 15\\tau^4 + 6\\tau^5, \\quad \\tau = t / T
        """
        s, ds = min_jerk_progress(t / self.duration)
        ds /= self.duration
        delta = self.q_goal - self.q_start
        return self.q_start + s * delta, ds * delta

    def done(self, t: float) -> bool:
        return t >= self.duration


def handle_speed_duration(
    model, q_start: np.ndarray, q_goal: np.ndarray, speed: float, samples: int = 21
) -> float:
    """The shortest duration [s] of a ``JointMove`` from ``q_start`` to ``q_goal`` [rad],
    (7,), whose end effector (the master's handle) peaks at no more than ``speed`` [m/s].

    Along the straight joint path q(s) = q_0 + s Δq the handle moves at
    ``‖J_v(q(s)) Δq‖ ṡ``, and the minimum-jerk profile peaks at ṡ = 1.875 / T:

    .. math:: T \\ge 1.875 \\max_s \\|J_v(q(s))\\,\\Delta q\\| / v_{max}

    (the maximum over ``samples`` points of the path, the ends included).
    """
    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    delta = q_goal - q_start
    if not np.any(delta):
        return 0.0
    fastest = max(
        float(np.linalg.norm(model.jacobian(q_start + s * delta)[:3] @ delta))
        for s in np.linspace(0.0, 1.0, samples)
    )
    return MIN_JERK_PEAK * fastest / speed


#: Robot time [s] a push must last before it pauses a move (a spike is not a push).
PUSH_S = 0.02


class PushWatch:
    """Whether a person pushes back on an arm that moves: its external torque

    .. math:: \\tau_{ext} = \\tau_J - g(q)

    beyond ``threshold`` on any joint for ``PUSH_S`` of robot time in a row. On a slow
    move (``lab_config.MASTER_JOINT_SPEED_MAX``) the arm's own inertia adds next to
    nothing to it, so what is left is the hand (and the model's error).

    Args:
        threshold: largest |τ_ext| per joint [N·m], (7,), that is not a push.
    """

    def __init__(self, threshold: np.ndarray) -> None:
        self.threshold = np.asarray(threshold, dtype=float)
        if self.threshold.shape != (7,) or not np.all(self.threshold > 0):
            raise ConfigError("startup.push_torque", "must be 7 positive torques in N·m")
        self._for = 0.0
        #: The external torque [N·m], (7,), of the latest state.
        self.tau_ext = np.zeros(7)

    def reset(self) -> None:
        self._for = 0.0

    def pushed(self, tau_ext: np.ndarray, elapsed: float) -> bool:
        """True once ``tau_ext`` [N·m], (7,) (``ArmModel.external_torque``), has stood
        beyond the threshold for ``PUSH_S``; ``elapsed`` [s] is the robot time this state
        adds."""
        self.tau_ext = np.asarray(tau_ext, dtype=float)
        over = not np.all(np.abs(self.tau_ext) <= self.threshold)  # NaN counts as a push
        self._for = self._for + elapsed if over else 0.0
        return self._for >= PUSH_S - 1e-9

    def joint(self) -> str:
        """The joint that pushes hardest against its threshold, with its τ_ext, in words."""
        ratio = np.abs(self.tau_ext) / self.threshold
        j = int(np.nanargmax(ratio)) if np.any(np.isfinite(ratio)) else 0
        return f"joint {j + 1}: {self.tau_ext[j]:+.1f} N·m (threshold {self.threshold[j]:.1f})"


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


class VerticalDescent:
    """The slave's last start-up motion: the peg straight down into the start hole.

    The end effector (the peg tip) follows the vertical line from ``lift`` [m] above its
    neutral position down to it, orientation fixed, with a minimum-jerk profile along the
    line peaking at ``speed`` [m/s]. Inverse kinematics places the arm at points every
    ``step`` [m] along the line (from the neutral pose upward, each solved from the one
    below it); the reference interpolates between them in joint space. Construction
    refuses (``ConfigError``) a line whose points the IK does not reach within
    ``POSITION_TOL``, that leaves the line by more than that between two points, that
    jumps more than ``MAX_JOINT_JUMP`` between points, or that comes within
    ``limit_margin`` of the robot's joint limits: the descent is checked before it runs.

    Args:
        model: the slave's model (end effector at the peg tip), with its robot's limits.
        q_neutral: the neutral pose [rad], (7,): the bottom of the line.
        lift: length of the line [m].
        step: distance [m] between IK points.
        speed: peak speed [m/s] along the line.
        limits: the robot's joint limits.
        limit_margin: distance [rad] every point keeps from them.
    """

    def __init__(
        self,
        model,
        q_neutral: np.ndarray,
        lift: float,
        step: float,
        speed: float,
        limits,
        limit_margin: float,
    ) -> None:
        from haptwin.control.arm.ik import IKDidNotConverge, solve_ik

        if not (lift > 0 and step > 0 and speed > 0):
            raise ConfigError("startup.descent", "lift, step and speed must be positive")
        q_neutral = np.asarray(q_neutral, dtype=float)
        bottom, rotation = model.ee_pose(q_neutral)
        n = max(2, int(np.ceil(lift / step)) + 1)
        heights = np.linspace(lift, 0.0, n)
        points = [q_neutral]
        for h in heights[-2::-1]:  # upward from the neutral pose, each from the one below
            target = bottom + np.array([0.0, 0.0, h])
            try:
                q = solve_ik(model, target, rotation, points[-1], tol=1e-10, max_iters=200)
            except IKDidNotConverge as exc:
                q = exc.q
            points.append(q)
        self.points = np.array(points[::-1])  # top first
        for k, (h, q) in enumerate(zip(heights, self.points, strict=True)):
            position = model.ee_pose(q)[0]
            off = float(np.linalg.norm(position - (bottom + [0.0, 0.0, h])))
            where = f"descent point {k + 1} of {n} ({h * 1000:.0f} mm above the neutral pose)"
            if off > POSITION_TOL:
                raise ConfigError(
                    "startup.descent", f"{where}: IK misses the line by {off * 1000:.1f} mm"
                )
            outside = limits.outside(q, limit_margin)
            if outside:
                raise ConfigError("startup.descent", f"{where}: {outside}")
            if k:
                jump = float(np.max(np.abs(q - self.points[k - 1])))
                if jump > MAX_JOINT_JUMP:
                    raise ConfigError("startup.descent", f"{where}: a joint jumps {jump:.3f} rad")
                middle = model.ee_pose(0.5 * (q + self.points[k - 1]))[0]
                expected = bottom + [0.0, 0.0, 0.5 * (h + heights[k - 1])]
                if np.linalg.norm(middle[:2] - expected[:2]) > POSITION_TOL:
                    raise ConfigError("startup.descent", f"{where}: the arm leaves the line")
        #: Joint angles [rad], (7,), at the top of the line (the approach's goal).
        self.q_top = self.points[0].copy()
        self.length = float(lift)
        #: Duration [s].
        self.duration = max(MIN_MOVE_S, MIN_JERK_PEAK * lift / speed)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref [rad], dq_ref [rad/s]) at ``t`` [s] after the descent began."""
        s, ds = min_jerk_progress(t / self.duration)
        ds /= self.duration
        u = s * (len(self.points) - 1)
        k = min(int(u), len(self.points) - 2)
        frac = u - k
        a, b = self.points[k], self.points[k + 1]
        return a + frac * (b - a), (b - a) * (len(self.points) - 1) * ds

    def done(self, t: float) -> bool:
        return t >= self.duration


#: Length [s] of the torque sensor's sample at rest (as the simulation's calibration).
CALIBRATION_S = 0.5
#: Fastest joint speed [rad/s] at which an arm counts as at rest for the calibration.
REST_SPEED = 0.02


def start_hole_descent(model, neutral_q, layout, startup, limits, margin: float):
    """The slave's descent into the start hole (``VerticalDescent``) from
    ``startup.approach_height`` above the start block, when ``neutral_q`` has the peg tip
    in that hole (within its half width, below that height); ``None`` for a neutral
    pose elsewhere (a lab file's own, reached by the approach alone). ``model``: the
    slave's; ``layout``: the task's (``TaskLayout``); ``limits``: the robot's joint
    limits, kept ``margin`` [rad] from."""
    neutral_q = np.asarray(neutral_q, dtype=float)
    tip = model.ee_pose(neutral_q)[0]
    hole = layout.start_hole
    top = layout.table_height + hole.height + startup.approach_height
    off_axis = float(np.hypot(tip[0] - hole.xy[0], tip[1] - hole.xy[1]))
    if not (off_axis < layout.hole_half_width and tip[2] < top):
        return None
    return VerticalDescent(
        model,
        neutral_q,
        top - tip[2],
        startup.descent_step,
        startup.descent_speed,
        limits,
        margin,
    )


def unregistered_neutral(model, neutral_q, layout, startup, limits, margin: float):
    """The neutral pose [rad], (7,), of both arms of a lab whose layout is not registered
    on its table: the approach pose above the start hole when ``neutral_q`` has the peg
    in it (``start_hole_descent``), else ``neutral_q``. The arms then couple above the
    board, and the experimenter guides the peg to register the layout; only a
    registered start hole is descended into."""
    descent = start_hole_descent(model, neutral_q, layout, startup, limits, margin)
    return np.asarray(neutral_q, dtype=float) if descent is None else descent.q_top


def measure_at_rest(driver, seconds: float = CALIBRATION_S, dt: float = 0.001):
    """The torque filter's noise (``KalmanNoise``) and the torque sensor's offset [N·m],
    (7,), from ``seconds`` of one arm's sensor at rest: τ_J − g(q) of consecutive states
    read outside torque control (the robot's own controller holding the arm). The noise
    is estimated by ``torque_filter.calibrate`` as the simulation does
    (``sim.session.calibrated_coupling``); the offset is the samples' mean, which an arm
    at rest should read as zero: the drivers remove it from every later τ_J
    (``tau_offset``), so that τ_ext = τ_J − g(q) starts from zero. Runs before control
    starts, never inside a tick.

    Raises ``ConfigError`` naming the joint when the arm moved (faster than
    ``REST_SPEED``) meanwhile: its motion would pass for sensor noise and offset.
    """
    from haptwin.control.laws.torque_filter import calibrate

    n = round(seconds / dt)
    samples = np.empty((n, 7))
    for i in range(n):
        state = driver.first_state()
        fast = np.abs(state.dq) > REST_SPEED
        if fast.any() or not np.all(np.isfinite(state.dq)):
            j = int(np.argmax(fast)) if fast.any() else 0
            raise ConfigError(
                "calibration",
                f"{driver.name}: joint {j + 1} moved at {state.dq[j]:.3f} rad/s while the torque "
                "filter was calibrated at rest; keep hands off the arm and start again",
            )
        samples[i] = driver.model.external_torque(state.q, state.tau_J)
    return calibrate(samples, dt), samples.mean(axis=0)


def calibrate_at_rest(driver, seconds: float = CALIBRATION_S, dt: float = 0.001):
    """The torque filter's noise alone (``measure_at_rest``)."""
    return measure_at_rest(driver, seconds, dt)[0]
