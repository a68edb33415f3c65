"""The console's commands that change the experiment's design on the master side.

Condition (§IV: none, position eq. 3, torque eqs. 4-6), channel weights (the haptic
negotiation's w_real, w_virtual) and the virtual fixture's gain and distance (eq. 1) act
on the master side alike in simulation (``sim.session``) and on real arms
(``runtime.lab_commands``); this is the one place that applies them.
"""

from __future__ import annotations

from haptwin.control.arm.master_side import MasterSide
from haptwin.control.config import ChannelWeights, Condition, FixtureConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.link.passivity import PassivityMode, check_torque_delay


def apply_design(master: MasterSide, command: object, link_delay_s: float = 0.0) -> bool:
    """Apply ``command`` to ``master`` if it is a design command; True if it was one.

    Refusals (an unknown condition, a weight outside [0, 1], joint torque coupling with
    passivity off over a link whose one-way delay ``link_delay_s`` [s] is above
    ``TORQUE_DELAY_LIMIT_S``) raise ``ConfigError`` and change nothing.
    """
    match command:
        case cmd.SetCondition(condition=c):
            condition = Condition.parse(c)
            mode = PassivityMode.OFF if master.port is None else PassivityMode.TWO_LAYER
            check_torque_delay(condition, link_delay_s, mode)
            master.set_condition(condition)
        case cmd.SetWeights(real=r, virtual=v):
            master.set_weights(ChannelWeights(r, v))
        case cmd.SetFixture(gain=g, distance=d):
            master.set_fixture(FixtureConfig(g, d))
        case _:
            return False
    return True
