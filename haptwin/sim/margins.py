"""Stability margins of joint torque coupling for a lightly held master (§IV-D/E).

The loop, linearised about both arms at rest in the same pose, per 1 ms tick (the
order of ``sim.session.SimSession.tick`` and of MuJoCo's semi-implicit step):

1. the master side filters the slave's last torque reading z_k (eqs. 4-5, at the
   converged gain): x ← A_kf x + K z_k, τ̂ = x[:7];
2. it commands u_m = −k_τ ∘ σ ∘ τ̂, where σ is the slope of the squash (eq. 6):
   0 at zero torque, 3τ²/θ² inside the threshold (3 just below it), 1 above it;
3. the hands push back with the linearised grip, τ_h = −K_h δq_m − D_h δq̇_m, where
   K_h = J_eeᵀ diag(k, k, k, k_r, k_r, k_r) J_ee + J_elbowᵀ k_e J_elbow, likewise D_h
   (``sim.hand.Hand``, the reference held still);
4. the slave side commands its PD toward the master (§IV-A),
   u_s = k_p ∘ (q_m − q_s) + k_d ∘ (q̇_m − q̇_s);
5. each arm accelerates, (M(q) + A) q̈ = u + τ_h − b q̇ (A the rotor armature, b the
   joints' viscous damping), and the slave's link-side sensor reads
   z_{k+1} = τ_J − g = u_s − A q̈_s, the torque that reaches its links;
6. q̇ ← q̇ + Δt q̈, q ← q + Δt q̇.

The loop is stable when every eigenvalue of that linear map lies inside the unit
circle; ``largest_stable_gain`` bisects a gain for the boundary.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.laws.torque_filter import observation, steady_state, transition
from haptwin.control.model import ArmModel
from haptwin.sim.hand import ELBOW_FRAME, Hand
from haptwin.sim.participant import Participant
from haptwin.sim.scene import SceneConfig
from haptwin.sim.sensor import SensorConfig
from haptwin.sim.session import SimSession
from haptwin.sim.world import SimConfig

#: Worst slope of the squash (eq. 6): d(τ³)/dτ just below |τ| = θ.
SQUASH_SLOPE_MAX = 3.0


@dataclass(frozen=True)
class LoopModel:
    """The torque-coupled twin linearised at rest; n joints (7 for the Panda).

    Attributes:
        dt: tick [s].
        inertia_master, inertia_slave: M(q) + A [kg·m²], (n, n), armature included.
        armature: A [kg·m²], (n,): rotor inertia, not seen by the link-side sensor.
        damping_master, damping_slave: viscous joint damping b [N·m·s/rad], (n,).
        hand_stiffness, hand_damping: K_h [N·m/rad], D_h [N·m·s/rad], (n, n).
        kp, kd: the slave's PD gains, (n,).
        filter_a, filter_gain: the converged Kalman filter x ← A x + K z, (2n, 2n), (2n, n).
    """

    dt: float
    inertia_master: np.ndarray
    inertia_slave: np.ndarray
    armature: np.ndarray
    damping_master: np.ndarray
    damping_slave: np.ndarray
    hand_stiffness: np.ndarray
    hand_damping: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    filter_a: np.ndarray
    filter_gain: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.kp)

    def closed_loop(self, feedback: np.ndarray) -> np.ndarray:
        """The one-tick map Φ of the state [q_m, q̇_m, q_s, q̇_s, x_kf, z], (6n+... ).

        ``feedback`` is the master's effective gain per joint, k_τ ∘ σ, (n,).
        """
        n = self.n
        size = 4 * n + self.filter_a.shape[0] + n
        qm, vm, qs, vs = (slice(i * n, (i + 1) * n) for i in range(4))
        xk = slice(4 * n, 4 * n + self.filter_a.shape[0])
        z = slice(xk.stop, size)
        eye = np.eye(size)
        # x⁺ = A x + K z  (step 1), as rows over the state at tick k
        x_next = np.zeros((self.filter_a.shape[0], size))
        x_next[:, xk] = self.filter_a
        x_next[:, z] = self.filter_gain
        # u_m = −diag(feedback) τ̂ − K_h q_m − (D_h + b) q̇_m  (steps 2-3)
        force_m = -np.diag(np.asarray(feedback, dtype=float)) @ x_next[:n]
        force_m[:, qm] -= self.hand_stiffness
        force_m[:, vm] -= self.hand_damping + np.diag(self.damping_master)
        # u_s = k_p (q_m − q_s) + k_d (q̇_m − q̇_s)  (step 4)
        u_s = np.zeros((n, size))
        u_s[:, qm] = np.diag(self.kp)
        u_s[:, qs] = -np.diag(self.kp)
        u_s[:, vm] = np.diag(self.kd)
        u_s[:, vs] = -np.diag(self.kd)
        force_s = u_s.copy()
        force_s[:, vs] -= np.diag(self.damping_slave)
        acc_m = np.linalg.solve(self.inertia_master, force_m)
        acc_s = np.linalg.solve(self.inertia_slave, force_s)
        phi = np.zeros((size, size))
        phi[vm] = eye[vm] + self.dt * acc_m
        phi[vs] = eye[vs] + self.dt * acc_s
        phi[qm] = eye[qm] + self.dt * phi[vm]
        phi[qs] = eye[qs] + self.dt * phi[vs]
        phi[xk] = x_next
        # z_{k+1} = u_s − A q̈_s − b q̇_s: the torque through the link-side sensor (step 5)
        phi[z] = u_s - np.diag(self.armature) @ acc_s
        phi[z, vs] -= self.damping_slave
        return phi

    def spectral_radius(self, feedback: np.ndarray) -> float:
        """Largest |eigenvalue| of the closed loop with effective gains ``feedback``."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop(feedback)))))


def largest_stable_gain(
    radius: Callable[[float], float],
    high: float,
    tolerance: float = 1e-3,
    unstable_at: float = 1.0,
) -> float:
    """The largest g in [0, ``high``] with ``radius(g) < unstable_at``, by bisection.

    Assumes the loop is stable at g = 0 and that stability is lost once, at a boundary
    (checked on a coarse grid first: the first unstable grid point bounds the search).
    Returns ``high`` when the whole range is stable, 0 when g = 0 already is not.
    """
    if radius(0.0) >= unstable_at:
        return 0.0
    grid = np.linspace(0.0, high, 17)[1:]
    low, top = 0.0, None
    for g in grid:
        if radius(float(g)) >= unstable_at:
            top = float(g)
            break
        low = float(g)
    if top is None:
        return high
    while top - low > tolerance:
        mid = 0.5 * (low + top)
        if radius(mid) < unstable_at:
            low = mid
        else:
            top = mid
    return low


def kalman_matrices(coupling: CouplingConfig, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The converged filter's A = (I − K H) F (2n, 2n) and K (2n, n) for ``coupling``."""
    gain, _, _ = steady_state(coupling.torque.kalman, dt)
    a = (np.eye(gain.shape[0]) - gain @ observation()) @ transition(dt)
    return a, gain


def hand_impedance(
    model: ArmModel, q: np.ndarray, participant: Participant
) -> tuple[np.ndarray, np.ndarray]:
    """K_h, D_h (7, 7) of ``sim.hand.Hand`` held still at ``q`` (step 3 of the module).

    The hand's rotational error log(R_ref R_mᵀ) is −J_ω δq to first order, and the
    force at rest is zero, so no geometric-stiffness term appears.
    """
    jac, jac_elbow, _ = model.ee_and_frame(q, ELBOW_FRAME)
    jac, jac_elbow = np.array(jac), np.array(jac_elbow)[:3]
    p = participant
    k = np.diag([p.stiffness] * 3 + [p.rot_stiffness] * 3)
    d = np.diag([p.damping] * 3 + [p.rot_damping] * 3)
    stiffness = jac.T @ k @ jac + p.elbow_stiffness * jac_elbow.T @ jac_elbow
    damping = jac.T @ d @ jac + p.elbow_damping * jac_elbow.T @ jac_elbow
    return stiffness, damping


#: The participant's parameters that make up the grip's impedance (``sim.hand.Hand``).
IMPEDANCE_FIELDS = (
    "stiffness",
    "damping",
    "rot_stiffness",
    "rot_damping",
    "elbow_stiffness",
    "elbow_damping",
)


def lightest_participant(count: int = 256) -> Participant:
    """The lightest grip among ``count`` drawn participants: each impedance parameter at
    its smallest drawn value (``Participant.draw`` of seeds 0..count−1), no tremor."""
    people = [Participant.draw(seed) for seed in range(count)]
    light = {name: min(getattr(p, name) for p in people) for name in IMPEDANCE_FIELDS}
    return dataclasses.replace(people[0], tremor=0.0, **light)


def loop_model(session: SimSession, participant: Participant) -> LoopModel:
    """The linearised loop of ``session``'s world and coupling at its neutral pose, the
    master held by ``participant`` (inertia, armature and joint damping from the MuJoCo
    model the simulation runs; Coulomb friction has no linearisation and is left out,
    which errs on the unstable side)."""
    world, coupling = session.world, session.coupling
    q = world.neutral_q
    master, slave = world.master, world.slave
    m = world.model
    armature = np.asarray(m.dof_armature[master.dof_index], dtype=float)
    stiffness, damping = hand_impedance(master.model, q, participant)
    a, gain = kalman_matrices(coupling, world.timestep)
    return LoopModel(
        dt=world.timestep,
        inertia_master=master.model.mass_matrix(q),
        inertia_slave=slave.model.mass_matrix(q),
        armature=armature,
        damping_master=np.asarray(m.dof_damping[master.dof_index], dtype=float),
        damping_slave=np.asarray(m.dof_damping[slave.dof_index], dtype=float),
        hand_stiffness=stiffness,
        hand_damping=damping,
        kp=np.asarray(coupling.slave.kp, dtype=float),
        kd=np.asarray(coupling.slave.kd, dtype=float),
        filter_a=a,
        filter_gain=gain,
    )


def single_joint_gain_margin(loop: LoopModel, joint: int, high: float = 4.0) -> float:
    """The largest effective gain k_τ σ on ``joint`` alone (every other joint's torque in
    the squash's flat centre, σ = 0) with the loop stable; ``high`` if all of [0, high] is."""

    def radius(g: float) -> float:
        feedback = np.zeros(loop.n)
        feedback[joint] = g
        return loop.spectral_radius(feedback)

    return largest_stable_gain(radius, high)


class StillHand:
    """Both hands holding the master at the grip pose ``q`` [rad], (7,): the end
    effector's position and orientation and the elbow's position there
    (``sim.hand.Hand``'s impedance), in the place of ``InteractiveHand`` in a
    ``SimSession``."""

    def __init__(self, hand: Hand, q: np.ndarray) -> None:
        self.hand = hand
        self.reference, self._rotation = hand.model.ee_pose(q)
        self._elbow = hand.model.frame_position(q, ELBOW_FRAME)

    def step(self, master: ArmState) -> np.ndarray:
        """τ_h [N·m], (7,), this tick."""
        return self.hand.torque(master, self.reference, self._rotation, self._elbow)

    @property
    def force(self) -> np.ndarray:
        """Last hand force [N], (3,)."""
        return self.hand.force


def dominant_mode(loop: LoopModel, feedback: np.ndarray) -> tuple[complex, np.ndarray, np.ndarray]:
    """The eigenvalue of largest modulus of the closed loop, with its right and left
    eigenvectors (normalised so that ``left @ right == 1``)."""
    phi = loop.closed_loop(feedback)
    values, right = np.linalg.eig(phi)
    i = int(np.argmax(np.abs(values)))
    values_t, left = np.linalg.eig(phi.T)
    j = int(np.argmin(np.abs(values_t - values[i])))
    r, w = right[:, i], left[:, j]
    return complex(values[i]), r, w / (w @ r)


def simulated_growth(
    sim: SimConfig,
    coupling: CouplingConfig,
    participant: Participant,
    loop: LoopModel,
    feedback: np.ndarray,
    duration: float = 3.0,
    amplitude: float = 0.02,
) -> float:
    """Growth rate [1/s] of the loop's least stable mode in the full simulation.

    The MuJoCo twin runs both sides of ``coupling`` in torque coupling with the squash
    set to the identity (σ = 1) and the master's k_τ set to ``feedback`` (the effective
    gains k_τ σ, which may exceed the configuration's cap of 1: this is an analysis),
    the master held still by ``participant`` (``StillHand``). Both arms start displaced
    along the linear model's least stable mode (real part, largest joint excursion
    ``amplitude`` [rad]); every tick the simulated state is projected on that mode's
    left eigenvector, and the rate is the least-squares slope of the logarithm of the
    modal amplitude. Compare with the linear ``log |λ|max / Δt``; negative is stable.
    """
    n = loop.n
    torque = dataclasses.replace(coupling.torque, squash_threshold=0.0)
    coupling = dataclasses.replace(coupling, condition=Condition.TORQUE, torque=torque)
    session = SimSession(sim, coupling, calibrate=not coupling.torque.calibrated)
    world = session.world
    _, right, left = dominant_mode(loop, feedback)
    start = right.real / np.max(np.abs(right.real[: 4 * n])) * amplitude
    q0 = world.neutral_q
    d, master, slave = world.data, world.master, world.slave
    world.reset(q0 + start[:n], q0 + start[2 * n : 3 * n])
    d.qvel[master.dof_index] = start[n : 2 * n]
    d.qvel[slave.dof_index] = start[3 * n : 4 * n]
    mujoco.mj_forward(world.model, d)
    for arm_loop in session.pair.loops:  # coupled from the displaced state: no walk
        arm_loop.engage()
    rng = np.random.default_rng([sim.seed, 0x3A])
    hand = Hand(participant, master.model, world.timestep, rng)
    assert session.hands is not None
    session.hands.interactive = StillHand(hand, q0)  # the interactive hand's place
    session.pair.master._k_tau = np.asarray(feedback, dtype=float).copy()
    ticks = int(round(duration / world.timestep))
    amplitude_log = np.empty(ticks)
    state = np.empty(len(right))
    for k in range(ticks):
        session.tick()
        m, s = master.read(), slave.read()
        if not m.ok:
            return float("inf")  # a reflex: the loop ran away
        state[:n], state[n : 2 * n] = m.q - q0, m.dq
        state[2 * n : 3 * n], state[3 * n : 4 * n] = s.q - q0, s.dq
        state[4 * n : -n] = session.pair.master.filter.state
        state[-n:] = slave.model.external_torque(s.q, s.tau_J)
        amplitude_log[k] = np.log(max(abs(left @ state), 1e-300))
    t = np.arange(1, ticks + 1) * world.timestep
    return float(np.polyfit(t, amplitude_log, 1)[0])


#: Upper end [effective k_τ σ] of the gain searched.
GAIN_SEARCH_MAX = 4.0
#: Simulated checks run at these multiples of each finite margin.
CHECK_FACTORS = (0.8, 1.25)


def joint_margins(loop: LoopModel, k_tau: np.ndarray, threshold: float) -> list[dict]:
    """Per joint: the effective-gain margin with that joint alone in the coupling and
    what it allows of k_τ where the squash's slope is 1 (above θ) and 3 (just below θ).

    ``unstable_torque_nm`` is the band of that joint's filtered torque |τ̂| in which the
    default k_τ leaves the loop unstable (slope 3τ²/θ² above margin / k_τ), or ``None``.
    """
    rows = []
    for j, default in enumerate(np.asarray(k_tau, dtype=float)):
        margin = single_joint_gain_margin(loop, j, GAIN_SEARCH_MAX)
        band = None
        if default > 0 and margin < SQUASH_SLOPE_MAX * default:
            band = [round(threshold * float(np.sqrt(margin / (SQUASH_SLOPE_MAX * default))), 3)]
            band.append(threshold)
        rows.append(
            {
                "joint": j + 1,
                "k_tau_default": float(default),
                "gain_margin": round(margin, 3),
                "searched_to": GAIN_SEARCH_MAX,
                "k_tau_max_above_threshold": round(margin, 3),
                "k_tau_max_below_threshold": round(margin / SQUASH_SLOPE_MAX, 3),
                "default_stable_above_threshold": bool(default < margin),
                "default_stable_below_threshold": bool(SQUASH_SLOPE_MAX * default < margin),
                "unstable_torque_nm": band,
            }
        )
    return rows


def margins_report(
    simulate: bool = True, quick: bool = False, sim: SimConfig | None = None
) -> dict:
    """Everything ``haptwin margins`` prints: the lightest grip, the linear margins per
    joint, the default k_τ vector at uniform slopes, and simulated checks of the margins."""
    # Frictionless joints: the linear loop has no Coulomb friction, so its simulated check
    # must not either; dry friction only holds joints still, so these margins are the
    # conservative ones.
    sim = sim or SimConfig(scene=SceneConfig(friction=False), sensor=SensorConfig.ideal())
    session = SimSession(sim, CouplingConfig())
    coupling = session.coupling
    participant = lightest_participant()
    loop = loop_model(session, participant)
    k_tau = np.asarray(coupling.torque.k_tau, dtype=float)
    threshold = coupling.torque.squash_threshold
    rows = joint_margins(loop, k_tau, threshold)
    uniform = {}
    for slope in (0.0, 1.0, SQUASH_SLOPE_MAX):
        value, _, _ = dominant_mode(loop, k_tau * slope)
        uniform[f"{slope:g}"] = {
            "growth_per_s": round(float(np.log(abs(value)) / loop.dt), 4),
            "frequency_hz": round(abs(float(np.angle(value))) / (2 * np.pi * loop.dt), 3),
        }
    checks = []
    if simulate:
        duration = 1.5 if quick else 3.0
        for row in rows:
            if row["gain_margin"] >= GAIN_SEARCH_MAX:
                continue
            for factor in CHECK_FACTORS[-1:] if quick else CHECK_FACTORS:
                feedback = np.zeros(loop.n)
                feedback[row["joint"] - 1] = factor * row["gain_margin"]
                value, _, _ = dominant_mode(loop, feedback)
                simulated = simulated_growth(sim, coupling, participant, loop, feedback, duration)
                checks.append(
                    {
                        "joint": row["joint"],
                        "gain": round(float(feedback[row["joint"] - 1]), 3),
                        "linear_growth_per_s": round(float(np.log(abs(value)) / loop.dt), 4),
                        "simulated_growth_per_s": round(simulated, 4),
                        "frequency_hz": round(
                            abs(float(np.angle(value))) / (2 * np.pi * loop.dt), 3
                        ),
                        "agree": bool((simulated < 0) == (np.log(abs(value)) < 0)),
                    }
                )
    m = session.world.model
    return {
        "pose": "neutral",
        "q": [round(float(v), 4) for v in session.world.neutral_q],
        "participant": {
            k: round(v, 3) for k, v in participant.as_dict().items() if k in IMPEDANCE_FIELDS
        },
        "squash_threshold_nm": threshold,
        "squash_slope_max": SQUASH_SLOPE_MAX,
        "joint_damping_master": [float(v) for v in m.dof_damping[session.world.master.dof_index]],
        "coulomb_friction_master_nm": [
            float(v) for v in m.dof_frictionloss[session.world.master.dof_index]
        ],
        "note": (
            "gain_margin: largest k_tau*slope on one joint with the others' torques in the "
            "squash's flat centre (slope 0), from the linearised loop's eigenvalues; "
            "Coulomb friction is left out of the linear model, the simulated checks "
            "include everything the MuJoCo scene has"
        ),
        "joints": rows,
        "default_uniform_slope": uniform,
        "checks": checks,
        "all_checks_agree": all(c["agree"] for c in checks),
    }
