"""Torque coupling over a 100 ms one-way link on the simulated twin: the operator shoves the
master and then holds its handle. Without passivity the delayed loop diverges (a joint
velocity violation stops an arm); with the TDPA or the two-layer tanks both arms come to
rest and each port's observed energy stays above −0.01 J."""

import numpy as np
import pytest

from haptwin.control.config import CouplingConfig
from haptwin.control.link.delay import LinkConfig
from haptwin.control.link.teleop import Teleoperation
from haptwin.errors import ConfigError
from haptwin.sim.world import SimConfig, TwinWorld

SHOVE_N, SHOVE_S = 8.0, 0.3  # operator's shove on the master's end effector, +y
HOLD_STIFFNESS, HOLD_DAMPING = 300.0, 20.0  # [N/m], [N·s/m]: then the hand holds the handle
ELBOW_STIFFNESS, ELBOW_DAMPING = 400.0, 30.0  # the second hand steadies the elbow
SECONDS, REST_S = 3.0, 1.0


def shove_and_hold(condition: str, delay_s: float, passivity: str, seconds: float = SECONDS):
    """Run the shove; returns (RMS joint velocity of both arms over the last ``REST_S``
    [rad/s], lowest observed energy of each port over the run [J] or None, the arms'
    errors, ticks run)."""
    world = TwinWorld(SimConfig(seed=1))
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        CouplingConfig(condition=condition),
        world.timestep,
        world.config.scene.layout.obstacle_centres(),
        link=LinkConfig(delay_s=delay_s),
        passivity=passivity,
    )
    model = world.master.model
    start = world.master.read()
    x0, elbow0 = start.ee_position, model.frame_position(start.q, "panda_link4")
    ticks = round(seconds / world.timestep)
    dq = np.zeros((ticks, 14))
    lowest = np.full(2, np.inf)
    errors: tuple = ()
    for k in range(ticks):
        m, s = world.master.read(), world.slave.read()
        out = teleop.tick(m, s, world.time)
        world.master.write(out.master.tau)
        world.slave.write(out.slave.tau)
        v = model.jacobian(m.q)[:3] @ m.dq
        if k * world.timestep < SHOVE_S:
            force = np.array([0.0, SHOVE_N, 0.0]) - HOLD_DAMPING * v
        else:
            force = HOLD_STIFFNESS * (x0 - m.ee_position) - HOLD_DAMPING * v
        jac_elbow = model.frame_jacobian(m.q, "panda_link4")[:3]
        elbow = model.frame_position(m.q, "panda_link4")
        f_elbow = ELBOW_STIFFNESS * (elbow0 - elbow) - ELBOW_DAMPING * (jac_elbow @ m.dq)
        world.master.apply_wrench("ee", np.concatenate([force, np.zeros(3)]))
        world.master.apply_wrench("panda_link4", np.concatenate([f_elbow, np.zeros(3)]))
        world.step()
        dq[k] = np.concatenate([m.dq, s.dq])
        if teleop.master.port is not None:
            lowest = np.minimum(
                lowest, [teleop.master.port.observed.min(), teleop.slave.port.observed.min()]
            )
        errors = m.errors + s.errors
        if errors:
            break
    rest = dq[max(0, k + 1 - round(REST_S / world.timestep)) : k + 1]
    rms = float(np.sqrt(np.mean(rest**2)))
    return rms, (None if teleop.master.port is None else lowest), errors, k + 1


@pytest.fixture(scope="module")
def runs():
    return {p: shove_and_hold("torque", 0.1, p) for p in ("off", "tdpa", "two-layer")}


def test_without_passivity_the_delayed_torque_coupling_keeps_oscillating(runs):
    rms, _, errors, ticks = runs["off"]
    # measured 0.43 rad/s a full 2 s after the shove; at 0 ms delay it rests at 0.0004
    assert errors or rms > 0.1


@pytest.mark.parametrize("passivity", ["tdpa", "two-layer"])
def test_with_passivity_both_arms_come_to_rest_and_no_port_generates_energy(runs, passivity):
    rms, lowest, errors, ticks = runs[passivity]
    assert not errors and ticks == round(SECONDS / 0.001)
    assert rms < 0.01  # measured 0.0007 rad/s (tdpa), 0.0084 rad/s (two-layer)
    assert lowest.min() >= -0.01


@pytest.mark.slow
def test_over_a_200_ms_link_torque_coupling_needs_passivity_and_the_tanks_complete_the_task():
    """The whole headless task under joint torque coupling over a 200 ms one-way link:
    without passivity it is refused before anything runs, naming passivity (the arm loops
    would latch ``link_delay``; the sides alone go unstable, the test above); over the
    two-layer tanks the task completes and no port's tank runs dry (H ≥ H_low ≥ 0)."""
    from haptwin.sim.headless_trial import TrialSpec, run_trial

    def trial(passivity: str):
        spec = TrialSpec(
            condition="torque",
            seed=0,
            participant_seed=0,
            max_time=60.0,
            link=LinkConfig(delay_s=0.2),
            passivity=passivity,
        )
        return run_trial(spec)

    with pytest.raises(ConfigError, match="passivity"):
        trial("off")
    stable, record = trial("two-layer")
    assert stable.completed, stable.reason
    columns = record.columns()
    for side in "ms":
        lowest = min(float(np.min(columns[f"energy_obs_{side}_{j}"])) for j in range(7))
        assert lowest >= 0.0, (side, lowest)


@pytest.mark.slow
def test_torque_coupling_over_the_tdpa_completes_the_task_at_100_ms_with_jitter_and_loss():
    """Over the TDPA (the master's port at its command, the slave's on its reference,
    their exchange counted through k_τ) the headless task under joint torque coupling
    completes over 100 ms one way, 20 ms jitter and 5 % loss, and neither port's observed
    energy falls below −0.01 J."""
    from haptwin.sim.headless_trial import TrialSpec, run_trial

    spec = TrialSpec(
        condition="torque",
        seed=3,
        participant_seed=3,
        max_time=60.0,
        link=LinkConfig(delay_s=0.1, jitter_s=0.02, loss=0.05, seed=3),
        passivity="tdpa",
    )
    outcome, record = run_trial(spec)
    assert outcome.completed, outcome.reason
    columns = record.columns()
    for side in "ms":
        lowest = min(float(np.min(columns[f"energy_obs_{side}_{j}"])) for j in range(7))
        assert lowest >= -0.01, (side, lowest)
