"""The two-layer tank on hand-computed energy sequences (one joint, Δt = 0.1 s)."""

import numpy as np
import pytest

from haptwin.control.link.passivity import MASTER_TANK_LEVEL_J, TANK_LEVEL_J, make_port
from haptwin.control.link.passivity_tank import TankPort
from haptwin.errors import ConfigError

DT = 0.1


def joint0(value: float) -> np.ndarray:
    v = np.zeros(7)
    v[0] = value
    return v


def test_the_tank_pays_for_the_torque_until_it_reaches_its_floor():
    tank = TankPort(DT, initial=0.1, low=0.0, share=0.0)
    # 0.5 N·m at 1 rad/s costs 0.05 J per tick: tick 1 paid in full
    tau = tank.shape(joint0(0.5), joint0(1.0), None)
    assert tau[0] == 0.5
    tank.account(tau, joint0(1.0))
    assert tank.observed[0] == pytest.approx(0.05)
    # tick 2: 0.05 J left, 1 N·m would cost 0.1 J → halved
    tau = tank.shape(joint0(1.0), joint0(1.0), None)
    assert tau[0] == pytest.approx(0.5)
    tank.account(tau, joint0(1.0))
    assert tank.observed[0] == pytest.approx(0.0)
    # empty: no torque that does work, but a torque the arm works against refills it
    assert tank.shape(joint0(1.0), joint0(1.0), None)[0] == 0.0
    tau = tank.shape(joint0(-2.0), joint0(1.0), None)
    assert tau[0] == -2.0
    tank.account(tau, joint0(1.0))
    assert tank.observed[0] == pytest.approx(0.2)


def test_the_surplus_is_shared_and_received_energy_is_counted_once():
    tank = TankPort(DT, initial=0.1, share=0.5, high=10.0)
    tank.account(joint0(-3.0), joint0(1.0))  # the arm puts in 0.3 J: level 0.4
    tank.shape(np.zeros(7), np.zeros(7), None)
    # half the 0.3 J surplus goes to the peer
    assert tank.outgoing[0] == pytest.approx(0.15)
    assert tank.observed[0] == pytest.approx(0.25)
    tank.shape(np.zeros(7), np.zeros(7), joint0(0.2))  # from the peer: level 0.45, sends 0.175
    tank.shape(np.zeros(7), np.zeros(7), joint0(0.2))  # the same packet again: nothing new
    assert tank.outgoing[0] == pytest.approx(0.15 + 0.175 + 0.0875)
    assert tank.observed[0] == pytest.approx(0.1875)


def test_energy_above_the_ceiling_is_discarded_as_dissipated():
    tank = TankPort(DT, initial=0.1, high=0.5, share=0.0)
    tank.account(joint0(-6.0), joint0(1.0))  # 0.6 J in: 0.7 → 0.5
    assert tank.observed[0] == pytest.approx(0.5)
    assert tank.dissipated[0] == pytest.approx(0.2)


def test_a_master_tank_harvests_only_when_its_tank_or_the_slave_s_is_low():
    """No damping while both tanks hold H_h = H_d / 2 or more; b · λ with λ rising from 0
    at H_h to 1 at H_low as the lower of the two levels falls."""
    tank = TankPort(DT, initial=0.2, low=0.0, high=0.5, share=0.0, harvest_damping=2.0)
    assert tank.harvest_below == pytest.approx(0.1)
    assert tank.shape(np.zeros(7), joint0(1.0), None)[0] == 0.0  # both at H_d: none
    tank.account(joint0(1.0), joint0(1.0))  # spent 0.1 J: at H_h, still none
    assert tank.shape(np.zeros(7), joint0(1.0), None)[0] == pytest.approx(0.0)
    tank.account(joint0(0.5), joint0(1.0))  # 0.05 J more: halfway from H_h to H_low
    assert tank.shape(np.zeros(7), joint0(1.0), None)[0] == pytest.approx(-2.0 * 0.5)
    tank.level[0] = 0.3  # above H_d, and the slave not yet told: none
    assert tank.shape(np.zeros(7), joint0(1.0), None)[0] == 0.0
    slave = np.full(7, 0.2)
    slave[0] = 0.0  # the slave's tank empty on joint 0: full damping there only
    tau = tank.shape(np.zeros(7), np.ones(7), None, slave)
    assert tau[0] == pytest.approx(-2.0)
    assert np.all(tau[1:] == 0.0)
    # The slave's level stands until it is told again: the next tick without it damps too.
    assert tank.shape(np.zeros(7), joint0(1.0), None)[0] == pytest.approx(-2.0)
    slave[0] = 0.075  # a quarter of the way down from H_h
    assert tank.shape(np.zeros(7), joint0(1.0), None, slave)[0] == pytest.approx(-2.0 * 0.25)


def test_a_master_tank_judges_the_slave_low_by_the_slave_s_own_threshold():
    """A small master tank (H_d 0.05 J, its own H_h 0.025 J) harvests for a slave whose
    tank of 0.3 J is low below 0.15 J: λ = (0.15 − H_s) / (0.15 − H_low)."""
    tank = TankPort(
        DT,
        initial=0.05,
        low=0.0,
        high=0.5,
        share=0.0,
        harvest_damping=2.0,
        peer_harvest_below=0.15,
    )
    slave = np.full(7, 0.2)  # above 0.15: no damping, though above the master's H_d too
    assert np.all(tank.shape(np.zeros(7), np.ones(7), None, slave) == 0.0)
    slave[0] = 0.1  # a third of the way down from 0.15 to H_low = 0
    tau = tank.shape(np.zeros(7), np.ones(7), None, slave)
    assert tau[0] == pytest.approx(-2.0 / 3)
    assert np.all(tau[1:] == 0.0)
    tank.level[1] = 0.0125  # the master's own tank halfway down from its H_h on joint 1
    assert tank.shape(np.zeros(7), np.ones(7), None)[1] == pytest.approx(-2.0 * 0.5)
    with pytest.raises(ConfigError, match="peer_harvest_below"):
        TankPort(DT, initial=0.05, low=0.01, peer_harvest_below=0.01)


def test_make_port_gives_the_master_a_small_tank_that_passes_the_operator_s_energy_on():
    master = make_port("two-layer", DT, master=True)
    slave = make_port("two-layer", DT)
    assert master.desired == MASTER_TANK_LEVEL_J < slave.desired == TANK_LEVEL_J
    assert master.peer_harvest_below == slave.harvest_below == TANK_LEVEL_J / 2
    assert slave.harvest_damping == 0.0 < master.harvest_damping


def test_an_impossible_tank_is_refused():
    with pytest.raises(ConfigError):
        TankPort(DT, initial=0.1, low=0.2)
    with pytest.raises(ConfigError, match="harvest_below"):
        TankPort(DT, initial=0.1, low=0.01, harvest_below=0.2)
