"""The design commands, applied to the master side alike by both runtimes."""

import pytest

from haptwin.control.arm.design_commands import apply_design
from haptwin.control.arm.master_side import MasterSide
from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.link.passivity import make_port
from haptwin.control.model import ArmModel
from haptwin.errors import ConfigError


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


def test_torque_coupling_over_a_slow_link_without_passivity_is_refused_and_nothing_changes(
    model,
):
    side = MasterSide(model, CouplingConfig(condition="position"), 0.001)
    with pytest.raises(ConfigError, match="passivity"):
        apply_design(side, cmd.SetCondition("torque"), link_delay_s=0.05)
    assert side.condition is Condition.POSITION
    # at the bound, and with a passivity port, it is taken
    assert apply_design(side, cmd.SetCondition("torque"), link_delay_s=0.02)
    side.set_condition("none")
    side.set_port(make_port("two-layer", 0.001, master=True))
    assert apply_design(side, cmd.SetCondition("torque"), link_delay_s=0.5)
    assert side.condition is Condition.TORQUE
