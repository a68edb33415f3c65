"""Probe of the master's wrist wobble under joint torque coupling (issue 14, finding 5).

Runs the paper's task once per variant with ideal torque sensors (seed 0, participant
0) and prints JSON: for joints 5 and 7 of the master, the amplitude (half the 1st-99th
percentile range) and the peak frequency of q_m band-passed to 0.2-3 Hz, their
correlation (−1 is antiphase), and the slave's mean |τ_ext|. Each variant switches one
suspect off by patching this process only (no haptwin file is changed):

- ``squash_identity``: eq. 6 replaced by the identity (threshold 0);
- ``kalman_bypass``: the filter of eqs. 4-5 passes its measurement through;
- ``grip_x2``: the participant's rotational and elbow grip twice as stiff and damped;
- ``damping_probe``: 1 N·m·s/rad of viscous damping on the master's joints;
- ``friction_probe`` (and ``none_friction_probe``, its baseline without feedback):
  Coulomb friction on both arms' joints, the φ1 values of Gaz et
  al., RA-L 2019 (MuJoCo ``frictionloss``);
- ``k_tau_half``: every k_τ halved;
- ``uniform_identity``: k_τ = 0.9 on every joint and no squash, so that the master
  receives the slave's torque vector merely scaled.

It also reports the share of the master's real-channel torque (0.2-3 Hz) that lies in
the self-motion directions of the master's grip (the null space of the stacked
end-effector and elbow Jacobians), where only the grip's elbow hold resists it.

Usage: ``python bench/torque_wobble.py [variant ...] [--max-time S]``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import time

import numpy as np

#: Coulomb friction [N·m] per joint (φ1 of Gaz et al., RA-L 2019, Table/eq. of τ_f).
GAZ_COULOMB = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)


def band(x: np.ndarray, dt: float, low: float = 0.2, high: float = 3.0) -> np.ndarray:
    """``x`` with only its ``low``-``high`` Hz content (FFT mask)."""
    spectrum = np.fft.rfft(x - x.mean())
    f = np.fft.rfftfreq(len(x), dt)
    spectrum[(f < low) | (f > high)] = 0.0
    return np.fft.irfft(spectrum, len(x))


def wobble(q: np.ndarray, dt: float) -> dict:
    """Amplitude [rad], peak frequency [Hz] of joints 5 and 7, and their correlation."""
    out = {}
    parts = {}
    for j in (4, 6):
        x = band(q[:, j], dt)
        parts[j] = x
        f = np.fft.rfftfreq(len(x), dt)
        p = np.abs(np.fft.rfft(x))
        out[f"amp_q{j + 1}_rad"] = round(float(np.percentile(x, 99) - np.percentile(x, 1)) / 2, 3)
        out[f"freq_q{j + 1}_hz"] = round(float(f[int(np.argmax(p))]), 2)
    out["corr_q5_q7"] = round(float(np.corrcoef(parts[4], parts[6])[0, 1]), 2)
    return out


def null_share(q: np.ndarray, tau: np.ndarray, dt: float, every: int = 20) -> float | None:
    """RMS share of ``tau`` (band-passed) in the master's self-motion directions:
    the torque's component along the null space of the end effector's Jacobian."""
    from haptwin.sim.world import SimConfig, arm_models

    model = arm_models(SimConfig().scene)["master"]
    banded = np.stack([band(tau[:, j], dt) for j in range(7)], axis=1)
    total = null = 0.0
    for k in range(0, len(q), every):
        jac = model.jacobian(q[k])
        basis = np.linalg.svd(jac)[2][6:]  # (1, 7): the self-motion direction
        t = banded[k]
        total += float(t @ t)
        null += float(np.sum((basis @ t) ** 2))
    return round(float(np.sqrt(null / total)), 3) if total > 0 else None


@contextlib.contextmanager
def variant(name: str):
    """Patch this process for one variant; undo afterwards."""
    from haptwin.control.arm import master_side
    from haptwin.sim import session, world

    saved = []

    def patch(obj, attr, value):
        saved.append((obj, attr, getattr(obj, attr)))
        setattr(obj, attr, value)

    if name == "kalman_bypass":

        class PassThrough(master_side.TorqueKalmanFilter):
            def update(self, z):  # noqa: D102
                self._x[:7] = z
                self._x[7:] = 0.0
                return self._x[:7]

        patch(master_side, "TorqueKalmanFilter", PassThrough)
    elif name == "grip_x2":
        draw = session.Participant.draw

        def stiffer(seed):
            p = draw(seed)
            return dataclasses.replace(
                p,
                rot_stiffness=min(20.0, 2 * p.rot_stiffness),
                rot_damping=2 * p.rot_damping,
                elbow_stiffness=2 * p.elbow_stiffness,
                elbow_damping=2 * p.elbow_damping,
            )

        patch(session.Participant, "draw", staticmethod(stiffer))
    elif name in ("damping_probe", "friction_probe", "none_friction_probe"):
        build = world.build_scene

        def with_joint_losses(config):
            m = build(config)
            for arm in ("master", "slave"):
                if name == "damping_probe" and arm == "slave":
                    continue
                for i in range(7):
                    dof = m.jnt_dofadr[m.joint(f"{arm}_panda_joint{i + 1}").id]
                    if name == "damping_probe":
                        m.dof_damping[dof] += 1.0
                    elif name == "none_friction_probe":
                        m.dof_frictionloss[dof] = GAZ_COULOMB[i]
                    else:
                        m.dof_frictionloss[dof] = GAZ_COULOMB[i]
            return m

        patch(world, "build_scene", with_joint_losses)
    try:
        yield
    finally:
        for obj, attr, value in reversed(saved):
            setattr(obj, attr, value)


def run(name: str, max_time: float) -> dict:
    """One trial of ``name``: the wobble figures and how the trial went."""
    from haptwin.control.config import CouplingConfig
    from haptwin.control.ipc.layout import FIELDS, SLICES
    from haptwin.sim.headless_trial import TrialSpec, run_trial
    from haptwin.sim.sensor import SensorConfig
    from haptwin.sim.world import SimConfig

    coupling = CouplingConfig()
    condition = "torque"
    if name in ("none", "position"):
        condition = name
    elif name == "none_friction_probe":
        condition = "none"
    elif name == "squash_identity":
        coupling = dataclasses.replace(
            coupling, torque=dataclasses.replace(coupling.torque, squash_threshold=0.0)
        )
    elif name == "k_tau_half":
        k = tuple(0.5 * v for v in coupling.torque.k_tau)
        coupling = dataclasses.replace(
            coupling, torque=dataclasses.replace(coupling.torque, k_tau=k)
        )
    elif name == "uniform_identity":
        torque = dataclasses.replace(coupling.torque, k_tau=(0.9,) * 7, squash_threshold=0.0)
        coupling = dataclasses.replace(coupling, torque=torque)
    spec = TrialSpec(
        condition=condition,
        max_time=max_time,
        sim=SimConfig(sensor=SensorConfig.ideal()),
        coupling=coupling,
    )
    wall = time.perf_counter()
    with variant(name):
        outcome, record = run_trial(spec)
    table = record.table()
    names = [n for n, _ in FIELDS]

    def col(field):
        a, b = SLICES[names.index(field)]
        return table[:, a:b]

    dt = 0.001
    result = {"variant": name, "condition": condition, **wobble(col("q_m"), dt)}
    result["null_share_tau_real"] = null_share(col("q_m"), col("tau_real"), dt)
    result["mean_abs_tau_ext_s_nm"] = round(float(np.abs(col("tau_ext_s")).mean()), 4)
    result["completed"] = outcome.completed
    result["completion_time_s"] = outcome.completion_time_s
    result["wall_s"] = round(time.perf_counter() - wall, 1)
    return result


VARIANTS = (
    "torque",
    "none",
    "position",
    "squash_identity",
    "kalman_bypass",
    "grip_x2",
    "damping_probe",
    "friction_probe",
    "k_tau_half",
    "uniform_identity",
    "none_friction_probe",
)


def margin_checks(friction: bool, factor: float = 1.25, duration: float = 3.0) -> list[dict]:
    """Growth [1/s] of the least stable mode with joint 1, 2 or 3 alone coupled at
    ``factor`` times its frictionless linear margin, in the simulated twin, with or
    without the Coulomb friction probe (``sim.margins.simulated_growth``)."""
    from haptwin.control.config import CouplingConfig
    from haptwin.sim.margins import (
        lightest_participant,
        loop_model,
        simulated_growth,
        single_joint_gain_margin,
    )
    from haptwin.sim.sensor import SensorConfig
    from haptwin.sim.session import SimSession
    from haptwin.sim.world import SimConfig

    sim = SimConfig(sensor=SensorConfig.ideal())
    session = SimSession(sim, CouplingConfig())
    light = lightest_participant()
    loop = loop_model(session, light)
    rows = []
    with variant("friction_probe" if friction else "torque"):
        for j in (0, 1, 2):
            margin = single_joint_gain_margin(loop, j)
            feedback = np.zeros(7)
            feedback[j] = factor * margin
            growth = simulated_growth(sim, session.coupling, light, loop, feedback, duration)
            rows.append(
                {
                    "check": "friction_probe" if friction else "frictionless",
                    "joint": j + 1,
                    "gain": round(float(feedback[j]), 3),
                    "linear_growth_frictionless_per_s": round(
                        float(np.log(loop.spectral_radius(feedback)) / loop.dt), 4
                    ),
                    "simulated_growth_per_s": round(growth, 4),
                }
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("variants", nargs="*", help=f"any of {VARIANTS} (default: all)")
    parser.add_argument("--max-time", type=float, default=40.0)
    parser.add_argument(
        "--margin-checks",
        action="store_true",
        help="instead of trials: joints 1-3 at 1.25x their margin, with and without friction",
    )
    args = parser.parse_args()
    if args.margin_checks:
        for friction in (False, True):
            for row in margin_checks(friction):
                print(json.dumps(row), flush=True)
        return
    for name in args.variants or VARIANTS:
        if name not in VARIANTS:
            parser.error(f"unknown variant {name!r}")
        print(json.dumps(run(name, args.max_time)), flush=True)


if __name__ == "__main__":
    main()
