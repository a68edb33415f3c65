"""The task's contacts at dt = 1 ms: the peg fits each hole, the puck slides when pushed."""

import numpy as np

from haptwin.sim.world import TwinWorld
from tests.sim.scripted import move_peg_to


def above(world, xy, height):
    """Point at ``height`` above the table top."""
    return world.config.scene.layout.at(xy, height)


def test_puck_at_rest_stays_at_rest(world: TwinWorld):
    start = world.puck_position()
    for _ in range(2000):
        world.master.write(np.zeros(7))
        world.slave.write(np.zeros(7))
        world.step()
    np.testing.assert_allclose(world.puck_position(), start, atol=1e-4)
    assert np.all(np.isfinite(world.data.qacc))


def test_peg_leaves_the_start_hole_and_reaches_the_bottom_of_the_finish_hole(world: TwinWorld):
    layout = world.config.scene.layout
    start, finish = layout.start_hole, layout.finish_hole
    move_peg_to(world, above(world, start.xy, start.height + 0.03))
    assert world.peg_tip()[2] > layout.at(start.xy, start.height + 0.02)[2]  # clear of the block
    move_peg_to(world, above(world, finish.xy, finish.height + 0.03))
    move_peg_to(world, above(world, finish.xy, finish.bottom_z), speed=0.02)
    tip = world.peg_tip()
    np.testing.assert_allclose(tip[:2], finish.xy, atol=layout.hole_clearance)
    assert tip[2] - world.site_position("finish_hole_bottom")[2] < 0.0015  # at the bottom
    assert world.slave.read().ok


def test_peg_goes_into_the_puck_and_pushing_slides_the_puck(world: TwinWorld):
    layout = world.config.scene.layout
    puck = layout.puck
    move_peg_to(world, above(world, layout.start_hole.xy, layout.start_hole.height + 0.03))
    move_peg_to(world, above(world, puck.start_xy, puck.height + 0.03))
    move_peg_to(world, above(world, puck.start_xy, puck.bottom_z), speed=0.02)
    assert world.peg_tip()[2] - world.site_position("puck_bottom")[2] < 0.0015
    before = world.puck_position()
    move_peg_to(
        world,
        above(world, (puck.start_xy[0], puck.start_xy[1] + 0.06), puck.bottom_z + 0.001),
        speed=0.03,
    )
    moved = world.puck_position() - before
    assert moved[1] > 0.05  # slid most of the 6 cm, the rest is the hole's clearance
    assert abs(moved[2]) < 1e-3  # still on the table
    assert world.slave.read().ok
