"""Console commands on real arms: what the master's process takes and what it refuses."""

import pytest

from haptwin.control.config import CouplingConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.lab_commands import LabCommandRefused, LabCommands
from haptwin.control.teleop import Teleoperation
from haptwin.errors import HaptwinError


@pytest.fixture
def lab(world):
    layout = world.layout
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        CouplingConfig(),
        world.timestep,
        layout.obstacle_centres(),
    )
    return LabCommands(teleop.master, layout)


def test_condition_and_obstacles_act_on_the_master_side(lab):
    lab.apply(cmd.SetCondition("position"))
    assert lab.master.condition.value == "position"
    assert lab.apply(cmd.AddObstacle("post", 0.40, 0.12)) == {"layout_version": 1}
    assert "post" in [o.name for o in lab.layout.obstacles]


def test_refused_commands_change_nothing(lab):
    before = (lab.layout, lab.layout_version)
    with pytest.raises(HaptwinError, match="exists already"):
        lab.apply(cmd.AddObstacle(lab.layout.obstacles[0].name, 0.4, 0.1))
    with pytest.raises(LabCommandRefused, match="real arms do not have"):
        lab.apply(cmd.StartTrial())
    with pytest.raises(LabCommandRefused, match="real arms do not have"):
        lab.apply(cmd.SetAutopilot(True))
    assert (lab.layout, lab.layout_version) == before


def test_the_trial_query_says_no_trial_runs(lab):
    assert lab.apply(cmd.GetTrial()) == {
        "trial_id": 0,
        "state": "idle",
        "started_at": None,
        "ended_at": None,
        "reason": "",
    }
