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

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import field
from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.supervisor import CommandRejected
from haptwin.sim.scene import SceneConfig
from haptwin.sim.world import SimConfig
from haptwin.task.layout import TaskLayout
from tests.fci.lab_steps import awaiting, confirm_until, couple, franky_lab
from tests.fci.test_fci import FRANKY_SIM_LOST_S, franky_sim_process, phases, wait_for, why

pytestmark = pytest.mark.fci

LAYOUT = TaskLayout(table_height=0.0)


@pytest.fixture(scope="module")
def lab(robot):
    process = franky_sim_process(sim=SimConfig(scene=SceneConfig(layout=LAYOUT)))
    supervisor = LabSupervisor(
        process,
        franky_lab(
            "127.0.0.1",
            "127.0.0.2",
            startup=StartupConfig(lost_command_s=FRANKY_SIM_LOST_S),
        ),
    )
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
