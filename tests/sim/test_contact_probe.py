"""Probes of the slave's contact force (``TwinWorld.slave_contact_vector``) against physics:
a known press at a hole's bottom reads back as that force, and the push that slides the
puck is Coulomb's μ times what presses the puck on the table."""

import numpy as np
import pytest

from haptwin.control.arm.ik import solve_ik
from haptwin.control.arm.neutral import downward_rotation
from haptwin.sim.scene import SceneConfig
from haptwin.sim.sensor import SensorConfig
from haptwin.sim.world import SimConfig, TwinWorld
from tests.sim.scripted import KD, KP, move_peg_to

G = 9.81


def press(world: TwinWorld, force: np.ndarray, ticks: int = 1500) -> None:
    """Command the slave with J^T f (and a little joint damping) and let it settle."""
    arm = world.slave
    for _ in range(ticks):
        state = arm.read()
        arm.write(arm.model.jacobian(state.q)[:3].T @ force - 5.0 * state.dq)
        world.master.write(np.zeros(7))
        world.step()


@pytest.fixture(scope="module")
def frictionless_world() -> TwinWorld:
    """Joint friction (``sim.friction``) holds part of a commanded press at rest, so the
    contact sensor is probed on joints without it: then all of ``Jᵀ f`` reaches the peg."""
    return TwinWorld(SimConfig(scene=SceneConfig(friction=False), sensor=SensorConfig.ideal()))


@pytest.mark.parametrize("force", [[0.0, 0.0, -8.0], [3.0, 0.0, -8.0], [0.0, -2.0, -4.0]])
def test_a_known_press_at_a_holes_bottom_reads_back_as_that_force(frictionless_world, force):
    # The neutral pose has the peg 2 mm above the start hole's bottom; the slave's gravity
    # compensation carries the peg, so the world holds exactly what the slave pushes.
    world = frictionless_world
    world.reset()
    press(world, np.array(force))
    reading = np.array(world.slave_contact_vector())
    np.testing.assert_allclose(reading, -np.array(force), atol=0.05 * np.linalg.norm(force))
    assert world.slave_contact_force() == pytest.approx(np.linalg.norm(reading))


def test_the_push_that_slides_the_puck_is_mu_times_its_load(world):
    layout = world.config.scene.layout
    puck, arm = layout.puck, world.slave
    move_peg_to(world, layout.at(layout.start_hole.xy, layout.start_hole.height + 0.03))
    move_peg_to(world, layout.at(puck.start_xy, puck.height + 0.03))
    move_peg_to(world, layout.at(puck.start_xy, puck.bottom_z), speed=0.02)
    # Slide 8 cm along +y at 3 cm/s, the peg pressed down on the puck's floor with 5 N.
    rotation, state = downward_rotation(arm.model), arm.read()
    start, q_ref = state.ee_position, state.q
    down = np.array([0.0, 0.0, -5.0])
    horizontal, vertical = [], []
    travel = int(0.08 / 0.03 * 1000)
    for k in range(travel):
        if k % 10 == 0:
            target = start + np.array([0.0, 0.03 * k / 1000, 0.0])
            q_ref = solve_ik(arm.model, target, rotation, q_ref, tol=1e-10)
        state = arm.read()
        jac = arm.model.jacobian(state.q)[:3]
        arm.write(KP * (q_ref - state.q) - KD * state.dq + jac.T @ down)
        world.master.write(np.zeros(7))
        world.step()
        if k > travel // 2:  # steady sliding
            fx, fy, fz = world.slave_contact_vector()
            horizontal.append(np.hypot(fx, fy))
            vertical.append(fz)
    assert world.puck_position()[1] - puck.start_xy[1] > 0.05  # it slid
    load = puck.mass * G + np.mean(vertical)  # the puck's weight plus the peg's press
    assert np.mean(vertical) > 3.0  # the press reached the puck's floor
    # Table and puck: MuJoCo takes the larger of the two geoms' coefficients, the puck's.
    assert np.mean(horizontal) == pytest.approx(puck.friction * load, rel=0.15)
