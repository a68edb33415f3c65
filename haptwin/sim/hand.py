"""The operator's hands on the master: impedance at the end effector, a hold on the elbow.

    f_h = K (x_ref − x_m) − D ẋ_m + f_tremor,    m_h = K_r log(R_ref R_mᵀ) − D_r ω_m,
    f_elbow = K_e (e_ref − e_m) − D_e ė_m,
    τ_h = J_mᵀ [f_h; m_h] + J_elbowᵀ f_elbow.

``Hand`` computes τ_h for given references, and keeps the wrenches behind it (``wrench``
at the end effector, ``elbow_force`` at the elbow link's origin) for the simulation to
apply where the hands hold the arm; ``SimulatedOperator`` (the autopilot) plans
the references from the task, ``InteractiveHand`` from a target the experimenter drags
in the console.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.ik import ik_step
from haptwin.control.arm.neutral import preferred_posture
from haptwin.control.laws.min_jerk import min_jerk, min_jerk_duration
from haptwin.control.model import ArmModel
from haptwin.sim.normal_blocks import NormalBlocks
from haptwin.sim.participant import Participant

ELBOW_FRAME = "panda_link4"
#: Ticks between the elbow reference's IK steps.
ELBOW_IK_TICKS = 10
#: Peak speed [m/s] of the hand toward a dragged target.
INTERACTIVE_SPEED = 0.15


def normal_source(rng: np.random.Generator | NormalBlocks) -> NormalBlocks:
    """Tremor draws from ``rng``: the given ``NormalBlocks`` (shared), or a new one."""
    return rng if isinstance(rng, NormalBlocks) else NormalBlocks(rng, 3)


class Tremor:
    """Band-limited hand tremor force [N], (3,): an AR(2) resonator per axis driven by
    white noise, scaled to standard deviation ``std`` around ``hz``,

    .. math:: y_k = a_1 y_{k-1} + a_2 y_{k-2} + g \\, n_k, \\quad n_k \\sim N(0, I_3).

    Per axis in plain floats (the same operations as on 3-vectors, in the same order).
    ``rng`` is a generator or a ``NormalBlocks`` shared with other hands on it.
    """

    def __init__(
        self, std: float, hz: float, dt: float, rng: np.random.Generator | NormalBlocks
    ) -> None:
        r, theta = 0.99, 2 * math.pi * hz * dt
        self._a1, self._a2 = 2 * r * math.cos(theta), -r * r
        c2 = math.cos(theta) ** 2
        variance = (1 + r * r) / ((1 - r * r) * ((1 + r * r) ** 2 - 4 * r * r * c2))
        self._gain = std / math.sqrt(variance) if std > 0 else 0.0
        self._y1 = [0.0, 0.0, 0.0]
        self._y2 = [0.0, 0.0, 0.0]
        self._normals = normal_source(rng)

    def sample_floats(self) -> list[float]:
        """The next tick's tremor force [N], three floats."""
        if self._gain == 0.0:
            return self._y1
        a1, a2, g = self._a1, self._a2, self._gain
        y = [
            a1 * y1 + a2 * y2 + g * n
            for y1, y2, n in zip(self._y1, self._y2, self._normals.next(), strict=True)
        ]
        self._y2, self._y1 = self._y1, y
        return y

    def sample(self) -> np.ndarray:
        """The next tick's tremor force [N], (3,)."""
        return np.array(self.sample_floats())


class ElbowPlanner:
    """Where a person keeps the master's elbow: the elbow of the arm's preferred posture
    (``neutral.preferred_posture``) for the current hand reference, followed by one IK
    step every ``ELBOW_IK_TICKS`` ticks so that no tick pays for a whole solve."""

    def __init__(self, model: ArmModel) -> None:
        self.model = model
        self.q = np.zeros(model.dof)
        self.rotation = np.eye(3)
        self.elbow = np.zeros(3)
        self._ticks = 0

    def grip(self, master: ArmState) -> None:
        """Start from the master's present posture and orientation."""
        self.q = master.q.copy()
        self.rotation = master.ee_rotation.copy()
        self.elbow = self.model.frame_position(master.q, ELBOW_FRAME)

    def update(self, reference: np.ndarray) -> np.ndarray:
        """The elbow reference [m], (3,), for the hand at ``reference`` [m]."""
        if self._ticks % ELBOW_IK_TICKS == 0:
            target = pin.SE3(self.rotation, np.asarray(reference, dtype=float))
            self.q, _, _ = ik_step(self.model, self.q, target, posture=preferred_posture(reference))
            self.elbow = self.model.frame_position(self.q, ELBOW_FRAME)
        self._ticks += 1
        return self.elbow


class Hand:
    """One participant's two hands on the master arm."""

    def __init__(
        self,
        participant: Participant,
        model: ArmModel,
        dt: float,
        rng: np.random.Generator | NormalBlocks,
    ) -> None:
        self.participant = participant
        self.model = model
        self._tremor = Tremor(participant.tremor, participant.tremor_hz, dt, rng)
        #: Last hand force at the end effector [N], (3,).
        self.force = np.zeros(3)
        #: Last wrench [f_h; m_h] at the end effector [N, N·m], (6,), base-frame axes.
        self.wrench = np.zeros(6)
        #: Last force of the other hand at the elbow (``ELBOW_FRAME``'s origin) [N], (3,).
        self.elbow_force = np.zeros(3)

    def torque(
        self,
        master: ArmState,
        reference: np.ndarray,
        rotation: np.ndarray,
        elbow_reference: np.ndarray | None,
    ) -> np.ndarray:
        """τ_h [N·m], (7,), pulling the end effector to ``reference`` [m] with orientation
        ``rotation``; the elbow is pulled to ``elbow_reference`` [m] or, if ``None``, only
        steadied (damping)."""
        # 3-vectors in plain floats, with the operations of the formulas above in their
        # order (numpy's per-call cost exceeds the arithmetic); products with the
        # Jacobians stay numpy's.
        p = self.participant
        jac, jac_elbow, elbow = self.model.ee_and_frame(master.q, ELBOW_FRAME)
        jac_elbow = jac_elbow[:3]
        dq = master.dq
        twist = (jac @ dq).tolist()
        k, d = p.stiffness, p.damping
        force = [
            k * (r - x) - d * v + f
            for r, x, v, f in zip(
                reference.tolist(),
                master.ee_position.tolist(),
                twist[:3],
                self._tremor.sample_floats(),
                strict=True,
            )
        ]
        self.force = np.array(force)
        k, d = p.rot_stiffness, p.rot_damping
        log = pin.log3(rotation @ master.ee_rotation.T).tolist()
        wrench = np.array([*force, *(k * e - d * w for e, w in zip(log, twist[3:], strict=True))])
        d, elbow_velocity = p.elbow_damping, (jac_elbow @ dq).tolist()
        if elbow_reference is None:
            elbow_force = [-d * v for v in elbow_velocity]
        else:
            k = p.elbow_stiffness
            elbow_force = [
                -d * v + k * (r - e)
                for v, r, e in zip(
                    elbow_velocity, elbow_reference.tolist(), elbow.tolist(), strict=True
                )
            ]
        self.wrench = wrench
        self.elbow_force = np.array(elbow_force)
        return jac.T @ wrench + jac_elbow.T @ self.elbow_force


class InteractiveHand:
    """The hand following a target the experimenter sets (the console's hand gizmo).

    A new target starts a minimum-jerk move from where the hand reference is; the
    orientation is held as gripped; the other hand keeps the elbow where a person would
    (``ElbowPlanner``), so that the arm's self-motion does not drift.
    """

    def __init__(self, hand: Hand) -> None:
        self.hand = hand
        self.elbow = ElbowPlanner(hand.model)
        self.reference = np.zeros(3)
        self.target = np.zeros(3)
        self._rotation = np.eye(3)
        self._move = (np.zeros(3), np.zeros(3), 0.0, 0.0)  # start, end, duration, t0

    def grip(self, master: ArmState) -> None:
        """Hold the master where it is."""
        self.reference = master.ee_position.copy()
        self.target = self.reference.copy()
        self._rotation = master.ee_rotation.copy()
        self._move = (self.reference, self.reference, 0.0, master.time)
        self.elbow.grip(master)

    def set_target(self, target: np.ndarray, t: float) -> None:
        """Move the hand to ``target`` [m], (3,), master base frame, from time ``t`` [s]."""
        target = np.asarray(target, dtype=float)
        duration = min_jerk_duration(
            float(np.linalg.norm(target - self.reference)), INTERACTIVE_SPEED
        )
        self._move = (self.reference.copy(), target, duration, t)
        self.target = target

    def step(self, master: ArmState) -> np.ndarray:
        """τ_h [N·m], (7,), this tick."""
        start, end, duration, t0 = self._move
        self.reference = min_jerk(start, end, duration, master.time - t0)
        elbow = self.elbow.update(self.reference)
        return self.hand.torque(master, self.reference, self._rotation, elbow)

    @property
    def force(self) -> np.ndarray:
        """Last hand force [N], (3,)."""
        return self.hand.force
