"""After a reset, the slave's align walk toward the master is checked against the task
before anything moves: on franky-sim, a hand leaves the master with the peg at the
table, the arms are stopped and reset, and the slave refuses the walk, naming the table.

The lab's layout is the one ``test_trial_on_franky`` registers in franky-sim's free
space (its table at the floor, the base's height); this module serves its own two FR3s.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import field
from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.arm_process import ArmProcessConfig, lab_models
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.process import ProcessConfig
from haptwin.sim.scene import SceneConfig
from haptwin.sim.world import SimConfig
from tests.fci.lab_steps import couple, franky_lab
from tests.fci.test_fci import FRANKY_SIM_LOST_S, NEUTRAL_Q, faults, franky_sim_process, wait_for
from tests.fci.test_fci import why as arms
from tests.fci.test_trial_on_franky import free_space_layout
from tests.helpers.arm_wraps import ArmWraps
from tests.helpers.scripted_hand import HandScript

pytestmark = pytest.mark.fci

HOSTS = ("127.0.0.15", "127.0.0.16")
#: Height [m] of the peg tip above the table where the hand leaves the master.
LOW = 0.004


@pytest.fixture(scope="module")
def lab_and_layout(fr3_library):
    from tests.fci.conftest import serving

    lab = franky_lab(
        HOSTS[0],
        HOSTS[1],
        startup=StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=FRANKY_SIM_LOST_S),
    )
    slave = lab_models(ArmProcessConfig("slave", lab, ProcessConfig()))["slave"]
    tip = slave.ee_pose(np.array(NEUTRAL_Q))[0]
    layout = free_space_layout(tip)
    s = layout.start_hole
    travel = layout.at(s.xy, s.height + 0.03)[2]
    side = (s.xy[0], s.xy[1] - 0.15)  # clear of both blocks and the puck
    low = layout.at(side, LOW)[2]
    path = [[*s.xy, travel], [*side, travel], [*side, low]]
    with serving(HOSTS):
        supervisor = LabSupervisor(
            franky_sim_process(sim=SimConfig(scene=SceneConfig(layout=layout))),
            lab,
            wrap=ArmWraps(hand=HandScript(path, segment_s=2.0)),
        )
        supervisor.start()
        try:
            yield supervisor, layout
        finally:
            supervisor.stop()


def test_the_align_walk_to_a_master_at_the_table_is_refused_and_nothing_moves(lab_and_layout):
    lab, layout = lab_and_layout
    assert couple(lab, 90), arms(lab)
    lab.send(cmd.StartTrial())  # the scripted hand takes the master along its path

    def tip_z() -> float:
        return float(field(lab.reader().latest(), "x_s")[2])

    # The slave follows the master down beside the start block, its peg at the table.
    table = layout.table_height
    assert wait_for(lambda: tip_z() < table + 0.01, 60), (tip_z(), arms(lab))
    lab.send(cmd.EStop())
    assert wait_for(lambda: all("estop" in f for f in faults(lab).values()), 2.0), arms(lab)
    # The damped stop brings the slave to rest (it was following the hand).
    still = lambda: np.max(np.abs(field(lab.reader().latest(), "dq_s"))) < 0.005  # noqa: E731
    assert wait_for(still, 10.0), field(lab.reader().latest(), "dq_s")
    before = field(lab.reader().latest(), "q_s").copy()
    lab.send(cmd.Reset())
    # The walk from the slave's pose toward the master's would keep the peg at the
    # table: refused before it starts, with the reason, latched until the next reset.
    assert wait_for(lambda: "startup" in faults(lab)["slave"], 5.0), arms(lab)
    reason = lab.status()["arms"]["slave"]["reason"]
    assert "refused" in reason and "the table" in reason, reason
    time.sleep(1.0)
    after = field(lab.reader().latest(), "q_s")
    assert np.max(np.abs(after - before)) < 0.01, after - before  # the slave stayed put
    assert "startup" in faults(lab)["slave"]
