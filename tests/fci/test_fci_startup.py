"""Start-up on franky-sim with the task's own neutral pose: each motion on the console's
word, the slave above the start hole first, then straight down into it.

franky-sim's arms stand on its floor: the lab's layout puts its table top there
(``table_height = 0``), so the start block, the hole and the obstacles stand on the floor
and the neutral pose has the peg in the start hole, 2 mm above its bottom.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from haptwin.control.arm.path_check import Keepout, PathCheck, joint_line
from haptwin.control.arm.safety import JOINT_MARGIN
from haptwin.control.arm.startup import start_hole_descent
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import field
from haptwin.control.lab_config import StartupConfig
from haptwin.control.limits import JointLimits
from haptwin.errors import HaptwinError
from haptwin.runtime.arm_process import ArmProcessConfig, lab_models, neutral_pose
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.supervisor import CommandRejected
from haptwin.sim.scene import SceneConfig
from haptwin.sim.world import SimConfig
from haptwin.task.layout import TaskLayout
from haptwin.task.layout_edit import edited_layout
from tests.fci.lab_steps import awaiting, confirm_until, couple, franky_lab
from tests.fci.test_fci import (
    FRANKY_SIM_LOST_S,
    faults,
    franky_sim_process,
    phases,
    wait_for,
    why,
)

pytestmark = pytest.mark.fci

LAYOUT = TaskLayout(table_height=0.0)
SIM = SimConfig(scene=SceneConfig(layout=LAYOUT))
LAB = franky_lab("127.0.0.1", "127.0.0.2", startup=StartupConfig(lost_command_s=FRANKY_SIM_LOST_S))


@pytest.fixture(scope="module")
def lab(robot):
    process = franky_sim_process(sim=SIM)
    supervisor = LabSupervisor(process, LAB)
    supervisor.start()
    yield supervisor
    supervisor.stop()


def test_nothing_moves_before_the_console_confirms_the_approach(lab):
    assert wait_for(lambda: awaiting(lab) == {"master": "approach", "slave": "approach"}, 30), (
        awaiting(lab),
        why(lab),
    )
    health = lab.status()["arms"]
    assert health["master"]["awaiting"] == health["slave"]["awaiting"] == "approach"
    # a word for another motion is refused and changes nothing
    with pytest.raises(CommandRejected, match="no arm waits for descend"):
        lab.send(cmd.ConfirmMotion("descend"))
    reader = lab.reader("slave")
    time.sleep(2.0)
    rows = reader.poll()
    for own in ("m", "s"):
        q = field(rows, f"q_{own}")
        assert np.max(np.abs(q - q[0])) < 0.01  # held where it stood
    assert phases(lab) == {"master": "to_neutral", "slave": "to_neutral"}


def obstacle_in_the_approach(q_slave: np.ndarray) -> cmd.MoveObstacle:
    """A move of obstacle_1 into the slave's approach from ``q_slave`` to above the start
    hole, where the product's own path check refuses it (found along the path)."""
    config = ArmProcessConfig("slave", LAB, franky_sim_process(sim=SIM))
    model = lab_models(config)["slave"]
    neutral = neutral_pose(config, model)
    limits = JointLimits.of("fr3")
    top = start_hole_descent(model, neutral, LAYOUT, LAB.startup, limits, JOINT_MARGIN).q_top
    path = joint_line(q_slave, top)
    for q in path[len(path) // 4 : -len(path) // 4]:
        tip = model.ee_pose(q)[0]
        move = cmd.MoveObstacle("obstacle_1", float(tip[0]), float(tip[1]), 0.03, 0.3)
        try:
            moved = edited_layout(LAYOUT, move)
        except HaptwinError:  # on a block, the puck or another obstacle
            continue
        keepout = Keepout.of(moved, LAB.startup.clearance)
        reason = PathCheck(model, keepout, path, limits, JOINT_MARGIN, "approach").run()
        if "obstacle obstacle_1" in reason:
            return move
    raise AssertionError("no place on the approach for an obstacle")


def test_an_obstacle_moved_in_the_console_changes_the_slaves_keep_out(lab):
    """The console's obstacle edit reaches the slave's process through the master's
    record: its approach, checked and offered, is checked anew and refused, naming the
    obstacle, and the arm stays put; with the obstacle back and a reset, it is offered
    again."""
    slave_q = field(lab.reader("slave").latest(), "q_s").copy()
    move = obstacle_in_the_approach(slave_q)
    assert lab.send(move).ok
    assert wait_for(lambda: "startup" in faults(lab)["slave"], 10), why(lab)
    reason = lab.status()["arms"]["slave"]["reason"]
    assert "approach above the start hole refused" in reason, reason
    assert "obstacle obstacle_1" in reason, reason
    time.sleep(0.5)
    q = field(lab.reader("slave").latest(), "q_s")
    assert np.max(np.abs(q - slave_q)) < 0.01, q - slave_q  # nothing moved
    home = LAYOUT.obstacles[0]
    assert lab.send(cmd.MoveObstacle(home.name, *home.xy, home.radius, home.height)).ok
    assert lab.send(cmd.Reset()).ok
    assert wait_for(lambda: awaiting(lab) == {"master": "approach", "slave": "approach"}, 30), (
        awaiting(lab),
        why(lab),
    )
    assert faults(lab) == {"master": [], "slave": []}


def test_the_slave_stops_above_the_start_hole_then_descends_vertically(lab):
    hole = np.array(LAYOUT.start_hole.xy)
    top = LAYOUT.start_hole.height + 0.03  # the tip 3 cm above the block's top
    lab.send(cmd.ConfirmMotion("approach"))
    assert wait_for(lambda: awaiting(lab)["slave"] == "descend", 90), (awaiting(lab), why(lab))
    tip = field(lab.reader("slave").latest(), "x_s")
    assert np.linalg.norm(tip[:2] - hole) < 0.01 and abs(tip[2] - top) < 0.01, tip
    reader = lab.reader("slave")
    assert lab.send(cmd.ConfirmMotion("descend")).ok
    assert wait_for(lambda: phases(lab)["slave"] in ("at_neutral", "align"), 60), why(lab)
    rows = reader.poll()
    tips = field(rows, "x_s")
    moving = tips[tips[:, 2] < tips[0, 2] - 0.002]  # from where the tip began to go down
    assert len(moving) > 100
    # straight down: never further off the hole's axis than a few mm of tracking error
    off_axis = np.linalg.norm(moving[:, :2] - hole, axis=1)
    assert np.max(off_axis) < 0.004, np.max(off_axis)
    bottom = LAYOUT.start_hole.bottom_z + 0.002
    assert abs(tips[-1, 2] - bottom) < 0.01, tips[-1]
    print(
        f"\ndescent: {len(moving)} rows, tip off the hole's axis at most "
        f"{np.max(off_axis) * 1000:.1f} mm, end {tips[-1, 2] * 1000:.1f} mm above the floor "
        f"(neutral {bottom * 1000:.0f} mm)"
    )


def test_coupling_engages_only_after_the_align_is_confirmed(lab):
    assert wait_for(lambda: awaiting(lab)["slave"] == "align", 30), (awaiting(lab), why(lab))
    time.sleep(1.0)
    assert phases(lab)["slave"] == "align" and phases(lab)["master"] in ("align", "at_neutral")
    confirmed = []
    assert confirm_until(lab, lambda: set(phases(lab).values()) == {"coupled"}, 60, confirmed)
    assert confirmed[0] == "align"
    assert couple(lab, 5)
