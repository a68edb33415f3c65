import numpy as np
import pytest

from haptwin.control.arm.arm_state import ArmMode
from haptwin.control.arm.ik import solve_ik
from haptwin.control.arm.neutral import downward_rotation
from haptwin.sim.driver import (
    COMMAND_NOT_FINITE,
    JOINT_POSITION_LIMITS_VIOLATION,
    CommandShapeError,
)
from haptwin.sim.friction import coulomb_viscous
from haptwin.sim.scene import SceneConfig
from haptwin.sim.sensor import SensorConfig
from haptwin.sim.world import SimConfig, TwinWorld
from tests.sim.scripted import KD, KP

ZERO = np.zeros(7)


def run(world, steps, master=ZERO, slave=ZERO):
    for _ in range(steps):
        world.master.write(master)
        world.slave.write(slave)
        world.step()


def test_gravity_compensation_holds_both_arms_still_under_zero_command(world):
    start = {name: arm.read().q for name, arm in world.arms.items()}
    run(world, 5000)
    for name, arm in world.arms.items():
        state = arm.read()
        assert np.max(np.abs(state.q - start[name])) < 1e-3, name
        assert state.ok
    assert world.time == pytest.approx(5.0)


def test_without_gravity_compensation_the_arm_would_fall(world):
    # Negative control: cancel the robot's gravity compensation and the arm moves.
    q0 = world.master.read().q
    g = world.master.model.gravity(q0)
    for _ in range(200):
        world.master.write(-g)
        world.slave.write(ZERO)
        world.step()
    assert np.max(np.abs(world.master.read().q - q0)) > 1e-2


def test_commands_are_clamped_and_rate_limited_as_franka_does(world):
    command = np.array([200.0, -200.0, 5.0, 0.0, 50.0, -50.0, 0.5])
    applied = []
    for _ in range(15):
        world.master.write(command)
        world.slave.write(ZERO)
        world.step()
        applied.append(world.master.read().tau_J_d)
    ticks = np.arange(1, 16)[:, None]
    expected = np.clip(np.sign(command) * ticks * 1.0, -np.abs(command), np.abs(command))
    expected = np.clip(expected, -np.array([87] * 4 + [12] * 3), np.array([87] * 4 + [12] * 3))
    np.testing.assert_allclose(np.array(applied), expected)
    assert applied[-1][4] == 12.0 and applied[-1][2] == 5.0


def test_tau_J_is_the_link_side_torque_in_static_contact(world):
    # At rest the sensor reads gravity alone.
    state = world.slave.read()
    np.testing.assert_allclose(state.tau_J, world.slave.model.gravity(state.q), atol=1e-9)
    # Hold a pose whose peg tip would be 3 mm below the start hole's bottom: once static,
    # the link feels the hole's reaction (−Jᵀ f_contact, the true external torque), and
    # the command reaches it less what the joints' dry friction holds.
    layout = world.config.scene.layout
    target = layout.at(layout.start_hole.xy, layout.start_hole.bottom_z - 0.003)
    q_target = solve_ik(world.slave.model, target, downward_rotation(world.slave.model), state.q)
    for _ in range(1500):
        state = world.slave.read()
        world.slave.write(KP * (q_target - state.q) - KD * state.dq)
        world.master.write(ZERO)
        world.step()
    state = world.slave.read()
    assert np.max(np.abs(state.dq)) < 5e-3  # quasi-static (soft contacts creep slowly)
    assert np.max(np.abs(state.tau_J_d)) > 0.5  # the hole really bears a load
    tau_ext = state.tau_J - world.slave.model.gravity(state.q)
    np.testing.assert_allclose(tau_ext, world.slave.tau_ext_true, atol=2e-3)
    assert np.max(np.abs(world.slave.tau_ext_true)) > 0.5
    coulomb, _ = coulomb_viscous()
    assert np.all(np.abs(tau_ext - state.tau_J_d) <= coulomb + 2e-3)


def test_without_friction_tau_J_is_the_command_plus_gravity_in_static_contact():
    world = TwinWorld(SimConfig(scene=SceneConfig(friction=False), sensor=SensorConfig.ideal()))
    layout = world.config.scene.layout
    state = world.slave.read()
    target = layout.at(layout.start_hole.xy, layout.start_hole.bottom_z - 0.003)
    q_target = solve_ik(world.slave.model, target, downward_rotation(world.slave.model), state.q)
    for _ in range(1500):
        state = world.slave.read()
        world.slave.write(KP * (q_target - state.q) - KD * state.dq)
        world.master.write(ZERO)
        world.step()
    state = world.slave.read()
    assert np.max(np.abs(state.tau_J_d)) > 0.5
    np.testing.assert_allclose(
        state.tau_J, state.tau_J_d + world.slave.model.gravity(state.q), atol=1e-3
    )


def test_tau_J_is_link_side_torque_while_accelerating(world):
    # Link side of the gear: the command plus gravity, less the joints' friction (dry
    # friction is a constraint force on the joint, damping a passive one) and the
    # rotor inertia's share.
    tau = np.array([0.8, -0.6, 0.4, -0.9, 0.3, -0.2, 0.1])
    q_before = world.master.read().q
    world.master.write(tau)
    world.slave.write(ZERO)
    world.step()
    state = world.master.read()
    armature = world.config.scene.armature
    d, dofs = world.data, world.master.dof_index
    friction = d.qfrc_constraint[dofs] + d.qfrc_passive[dofs]
    assert np.all(np.abs(friction) > 0.05)  # joint 7 (0.1 N·m) is held, the others slip
    np.testing.assert_allclose(state.tau_J_d, tau)
    np.testing.assert_allclose(
        state.tau_J,
        tau + friction + world.master.model.gravity(q_before) - armature * d.qacc[dofs],
        atol=1e-6,
    )


def test_driving_a_joint_into_its_limit_triggers_the_reflex_and_holds_the_arm(world):
    # Joint 7 toward its upper limit at about 1 rad/s (below the 2.61 rad/s velocity limit).
    def push():
        return np.array([0, 0, 0, 0, 0, 0, 1.0 - world.master.read().dq[6]])

    for _ in range(6000):
        world.master.write(push())
        world.slave.write(ZERO)
        world.step()
        if world.master.read().mode is ArmMode.REFLEX:
            break
    state = world.master.read()
    assert state.mode is ArmMode.REFLEX
    assert JOINT_POSITION_LIMITS_VIOLATION in state.errors
    assert state.q[6] >= world.master.model.q_upper[6] - 0.01
    # Held: further commands do nothing, nothing moves, no torque is applied.
    run(world, 500, master=np.full(7, 5.0))
    after = world.master.read()
    np.testing.assert_array_equal(after.q, state.q)
    np.testing.assert_array_equal(after.dq, ZERO)
    np.testing.assert_array_equal(after.tau_J_d, ZERO)
    assert world.slave.read().ok  # the other arm is unaffected
    # Recovery releases the brakes and the arm can move away from the limit.
    world.master.recover()
    run(world, 300, master=np.array([0, 0, 0, 0, 0, 0, -0.5]))
    recovered = world.master.read()
    assert recovered.ok and recovered.q[6] < state.q[6]


def test_a_non_finite_command_stops_the_arm(world):
    world.slave.write(np.array([0, 0, np.nan, 0, 0, 0, 0.0]))
    world.step()
    state = world.slave.read()
    assert state.mode is ArmMode.REFLEX and COMMAND_NOT_FINITE in state.errors
    assert np.all(np.isfinite(state.tau_J_d))


def test_a_command_of_the_wrong_shape_raises_and_changes_nothing(world):
    world.slave.write(np.full(7, 0.5))
    with pytest.raises(CommandShapeError, match="shape"):
        world.slave.write(np.zeros(6))
    world.master.write(ZERO)
    world.step()
    np.testing.assert_allclose(world.slave.read().tau_J_d, np.full(7, 0.5))


def trajectory(seed, sensor=None, steps=400):
    world = TwinWorld(SimConfig(seed=seed, sensor=sensor or SensorConfig()))
    tau = np.array([1.0, -2.0, 0.5, 1.5, 0.2, -0.3, 0.1])
    rows = []
    for k in range(steps):
        world.master.write(tau * np.sin(k / 50))
        world.slave.write(-tau * np.sin(k / 70))
        world.step()
        rows.append(np.concatenate([world.master.read().q, world.slave.read().tau_J]))
    return np.array(rows)


def test_same_seed_same_trajectory_and_another_seed_other_links_and_sensor_stream():
    first, again, other = trajectory(7), trajectory(7), trajectory(8)
    np.testing.assert_array_equal(first, again)
    # Each seed gives the arms other link errors (their e(q)), so the motion differs too.
    assert np.max(np.abs(first[:, :7] - other[:, :7])) > 1e-4
    assert np.max(np.abs(first[:, 7:] - other[:, 7:])) > 0.01
    # Without e(q), physics does not depend on the seed; the sensor's noise does.
    exact = SensorConfig(bias=False)
    first, other = trajectory(7, exact), trajectory(8, exact)
    np.testing.assert_allclose(first[:, :7], other[:, :7], atol=1e-12)
    assert np.max(np.abs(first[:, 7:] - other[:, 7:])) > 0.01


def test_sensor_noise_has_the_configured_spread():
    world = TwinWorld(SimConfig(sensor=SensorConfig(noise_std=0.1, bias=False), seed=5))
    samples = []
    for _ in range(2000):
        world.master.write(ZERO)
        world.slave.write(ZERO)
        world.step()
        state = world.master.read()
        samples.append(state.tau_J - world.master.model.gravity(state.q))
    std = np.std(np.array(samples), axis=0)
    np.testing.assert_allclose(std, 0.1, rtol=0.1)
