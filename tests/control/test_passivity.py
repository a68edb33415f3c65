"""The TDPA port on hand-computed energy sequences (one joint moving, Δt = 0.1 s)."""

import numpy as np
import pytest

from haptwin.control.link.passivity import PassivityMode, TdpaPort, make_port
from haptwin.control.link.passivity_tank import TankPort
from haptwin.errors import ConfigError

DT = 0.1


def joint0(value: float) -> np.ndarray:
    v = np.zeros(7)
    v[0] = value
    return v


def test_the_controller_lets_out_only_what_the_peer_put_in_and_books_the_rest():
    port = TdpaPort(DT)
    peer = joint0(0.3)  # the peer's arm has put 0.3 J into the network
    # tick 1: 2 N·m at 1 rad/s wants 0.2 J, 0.3 J owed → untouched
    tau = port.shape(joint0(2.0), joint0(1.0), peer)
    assert tau[0] == 2.0
    port.account(tau, joint0(1.0))
    assert port.observed[0] == pytest.approx(0.1)
    # tick 2: 0.1 J left, 1 W allowed, 2 W asked → α = (2 − 1)/1² = 1, τ = 2 − 1·1
    tau = port.shape(joint0(2.0), joint0(1.0), peer)
    assert tau[0] == pytest.approx(1.0)
    assert port.dissipated[0] == pytest.approx(0.1)
    port.account(tau, joint0(1.0))
    assert port.observed[0] == pytest.approx(0.0)
    # tick 3: nothing owed → α = 2, τ = 0, 0.2 J more dissipated
    tau = port.shape(joint0(2.0), joint0(1.0), peer)
    assert tau[0] == pytest.approx(0.0)
    assert port.dissipated[0] == pytest.approx(0.3)
    port.account(tau, joint0(1.0))
    assert port.observed[0] == pytest.approx(0.0)
    assert not port.dissipated[1:].any()


def test_energy_the_arm_puts_in_is_sent_on_and_never_shaped():
    port = TdpaPort(DT)
    # the arm moves at 1 rad/s against −2 N·m: 0.2 J into the network per tick
    for _ in range(3):
        tau = port.shape(joint0(-2.0), joint0(1.0), None)
        assert tau[0] == -2.0
        port.account(tau, joint0(1.0))
    assert port.outgoing[0] == pytest.approx(0.6)
    assert port.observed[0] == 0.0 and port.dissipated[0] == 0.0


def test_a_reordered_or_lost_energy_packet_never_lowers_what_is_owed():
    port = TdpaPort(DT)
    port.shape(np.zeros(7), np.zeros(7), joint0(0.5))
    port.shape(np.zeros(7), np.zeros(7), joint0(0.4))  # an older packet, overtaken
    assert port.observed[0] == pytest.approx(0.5)


def test_torque_held_past_the_controller_shows_as_negative_observed_energy():
    port = TdpaPort(DT)
    tau = port.shape(joint0(3.0), joint0(1.0), joint0(0.0))
    assert tau[0] == 0.0
    port.account(joint0(3.0), joint0(1.0))  # a rate limit let 3 N·m through anyway
    assert port.observed[0] == pytest.approx(-0.3)
    # the deficit is paid back: the next tick's 1 J from the peer leaves 0.7 J
    tau = port.shape(joint0(10.0), joint0(1.0), joint0(1.0))
    assert tau[0] == pytest.approx(7.0)


def test_modes_parse_and_an_unknown_one_is_refused():
    assert make_port("off", 0.001) is None
    assert isinstance(make_port(PassivityMode.TDPA, 0.001, master=True), TdpaPort)
    assert isinstance(make_port("two-layer", 0.001), TankPort)
    with pytest.raises(ConfigError):
        make_port("wave", 0.001)


def test_the_reserve_keeps_back_what_the_rate_limit_spends_ramping_down():
    port = TdpaPort(DT, rate_max=10.0)
    port.shape(joint0(2.0), joint0(0.0), joint0(1.0))
    port.account(joint0(2.0), joint0(0.0))  # holding 2 N·m, still: nothing spent
    # at 1 rad/s, ramping 2 N·m to zero at 10 N·m/s takes 0.2 s at 1 N·m average: 0.2 J
    tau = port.shape(joint0(20.0), joint0(1.0), joint0(1.0))
    assert tau[0] == pytest.approx((1.0 - 0.2) / DT / 1.0)


def test_under_a_power_scale_a_tank_counts_kappa_here_and_one_over_kappa_at_the_peer():
    """Torque coupling renders κ = k_τ of the slave's torque: a joule at the slave's port is
    κ J at the master's (Colgate 1991's scaled passivity). The master's tank books what the
    slave sent times κ, and sends 1/κ of what it takes out of itself."""
    tank = TankPort(DT, initial=0.1, share=0.0)
    tank.set_power_scale(joint0(0.5) + np.r_[0.0, np.ones(6)])  # κ = 0.5 on joint 0
    tank.shape(np.zeros(7), np.zeros(7), np.full(7, 0.4))  # the slave sent 0.4 J
    assert tank.observed[0] == pytest.approx(0.1 + 0.2)
    assert np.allclose(tank.observed[1:], 0.1 + 0.4)
    tank.shape(np.zeros(7), np.zeros(7), np.full(7, 0.3))  # an older packet: nothing
    assert tank.observed[0] == pytest.approx(0.3)
    sender = TankPort(DT, initial=0.1, share=1.0)
    sender.set_power_scale(0.5)
    sender.level[0] = 0.3  # 0.2 J above H_d, all of it sent: 0.4 J at the peer
    sender.shape(np.zeros(7), np.zeros(7), None)
    assert sender.outgoing[0] == pytest.approx(0.4) and sender.observed[0] == pytest.approx(0.1)
    for bad in (0.0, -0.5, 1.5, float("nan")):
        with pytest.raises(ConfigError):
            TankPort(DT).set_power_scale(bad)
