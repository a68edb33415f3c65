"""The design commands, applied to the master side alike by both runtimes."""

import pytest

from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.design_commands import apply_design
from haptwin.control.ipc import commands as cmd
from haptwin.control.master_side import MasterSide
from haptwin.control.model import ArmModel


@pytest.fixture(scope="module")
def model():
    return ArmModel()


def test_each_design_command_reaches_the_master_side(model):
    side = MasterSide(model, CouplingConfig(condition="none"), 0.001)
    assert apply_design(side, cmd.SetCondition("torque"))
    assert side.condition is Condition.TORQUE
    assert apply_design(side, cmd.SetWeights(0.25, 0.75))
    assert (side.weights.target.real, side.weights.target.virtual) == (0.25, 0.75)
    assert apply_design(side, cmd.SetFixture(gain=2.0, distance=0.08))
    assert (side.fixture.gain, side.fixture.distance) == (2.0, 0.08)
    assert not apply_design(side, cmd.GetTrial())  # not a design command: left to the caller
