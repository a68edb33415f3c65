"""The three conditions on the simulated twin: a blocked slave is felt at the master."""

import numpy as np
import pinocchio as pin
import pytest

from haptwin.control.config import CouplingConfig
from haptwin.control.link.teleop import Teleoperation
from haptwin.sim.world import SimConfig, TwinWorld

PUSH_N = 8.0  # operator's push on the master's end effector, +x
HAND_DAMPING = 20.0  # [N·s/m] of the operator's arm
GRIP_STIFFNESS, GRIP_DAMPING = 5.0, 0.5  # [N·m/rad], [N·m·s/rad]: the grip keeps the peg upright
ELBOW_STIFFNESS, ELBOW_DAMPING = 400.0, 30.0  # [N/m], [N·s/m]: the second hand on the elbow
TICKS = 400


def operator_hands(model, state, rotation0, elbow0):
    """Both of the operator's hands on the master (the paper's task needs both): one pushes
    the end effector along +x and holds its orientation, the other steadies the elbow.
    Their wrenches [N, N·m], (6,) each, at the end effector and at the elbow."""
    jac = model.jacobian(state.q)
    twist = jac @ state.dq
    force = np.array([PUSH_N, 0.0, 0.0]) - HAND_DAMPING * twist[:3]
    moment = GRIP_STIFFNESS * pin.log3(rotation0 @ state.ee_rotation.T) - GRIP_DAMPING * twist[3:]
    jac_elbow = model.frame_jacobian(state.q, "panda_link4")[:3]
    elbow = model.frame_position(state.q, "panda_link4")
    f_elbow = ELBOW_STIFFNESS * (elbow0 - elbow) - ELBOW_DAMPING * (jac_elbow @ state.dq)
    return np.concatenate([force, moment]), np.concatenate([f_elbow, np.zeros(3)])


def push_master(condition: str):
    """Push the master toward +x while the slave's peg sits in the start hole (2 mm clearance)."""
    world = TwinWorld(SimConfig(seed=1))
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        CouplingConfig(condition=condition),
        world.timestep,
        world.config.scene.layout.obstacle_centres(),
    )
    start_master = world.master.read().ee_position
    start_slave = world.slave.read().ee_position
    rotation0 = world.master.read().ee_rotation
    elbow0 = world.master.model.frame_position(world.master.read().q, "panda_link4")
    opposition, taus = [], []
    for _ in range(TICKS):
        master, slave = world.master.read(), world.slave.read()
        out = teleop.tick(master, slave, world.time)
        world.master.write(out.master.tau)
        world.slave.write(out.slave.tau)
        hand, elbow = operator_hands(world.master.model, master, rotation0, elbow0)
        world.master.apply_wrench("ee", hand)
        world.master.apply_wrench("panda_link4", elbow)
        world.step()
        jac = world.master.model.jacobian(master.q)[:3]
        # Virtual power of the master command along the push: negative when it resists.
        opposition.append(out.master.tau @ (jac.T @ np.array([1.0, 0.0, 0.0])))
        taus.append(out.master.tau)
        assert master.ok and slave.ok
    travel_master = world.master.read().ee_position - start_master
    travel_slave = world.slave.read().ee_position - start_slave
    return np.array(opposition), np.array(taus), travel_master, travel_slave


@pytest.fixture(scope="module")
def runs():
    return {c: push_master(c) for c in ("none", "position", "torque")}


@pytest.mark.parametrize("condition", ["none", "position", "torque"])
def test_the_slave_is_blocked_by_the_hole_wall(runs, condition):
    travel_slave = runs[condition][3]
    assert travel_slave[0] < 0.004  # 2 mm clearance, plus the peg's tilt


def test_without_feedback_the_master_feels_nothing_and_runs_ahead(runs):
    opposition, taus, travel_master, _ = runs["none"]
    assert not taus.any()
    assert travel_master[0] > 0.05


@pytest.mark.parametrize("condition", ["position", "torque"])
def test_with_feedback_the_master_feels_the_obstacle(runs, condition):
    opposition, _, travel_master, _ = runs[condition]
    # Over the last half of the push the command resists it, by several N along x.
    assert np.mean(opposition[TICKS // 2 :]) < -3.0
    # and the master travels much less than a free one. Joint friction slows the free
    # master too (8.1 cm against 9.1 cm without it) and the coupled one hardly more
    # (4.3 cm and 4.4 cm under position coupling), hence 0.6 rather than 0.5.
    assert travel_master[0] < 0.6 * runs["none"][2][0]
