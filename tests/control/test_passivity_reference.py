"""The slave's TDPA port on its reference, on hand-computed sequences (one joint, Δt = 0.1 s)."""

import numpy as np
import pytest

from haptwin.control.link.passivity import TdpaPort, make_port
from haptwin.control.link.passivity_reference import TdpaReferencePort
from haptwin.errors import ConfigError

DT = 0.1
Q = np.zeros(7)


def joint0(value: float) -> np.ndarray:
    v = np.zeros(7)
    v[0] = value
    return v


def test_the_reference_moves_the_world_only_as_far_as_the_master_paid_and_drifts_by_the_cut():
    port = TdpaReferencePort(DT, drift_return=0.0)
    # the slave pushes 2 N·m on the world; the master's arm put 0.3 J in
    q, dq = port.reference(Q, joint0(1.0), joint0(2.0), joint0(0.3))
    assert dq[0] == 1.0 and q[0] == 0.0  # 0.2 J of the 0.3 J owed: untouched
    assert port.observed[0] == pytest.approx(0.1)
    # 0.1 J left: 1 W allowed of the 2 W asked → q̇_d = 1 W / 2 N·m = 0.5 rad/s
    q, dq = port.reference(Q, joint0(1.0), joint0(2.0), joint0(0.3))
    assert dq[0] == pytest.approx(0.5)
    assert port.dissipated[0] == pytest.approx(0.1)  # (2 − 1) W · 0.1 s
    assert port.drift[0] == pytest.approx(-0.05) and q[0] == pytest.approx(-0.05)
    assert port.observed[0] == pytest.approx(0.0)
    # nothing owed: the reference stands still, the drift grows by the whole step
    q, dq = port.reference(Q, joint0(1.0), joint0(2.0), joint0(0.3))
    assert dq[0] == pytest.approx(0.0) and q[0] == pytest.approx(-0.15)
    assert not port.drift[1:].any() and not port.dissipated[1:].any()


def test_motion_the_world_drives_is_energy_sent_on_and_free_motion_costs_nothing():
    port = TdpaReferencePort(DT)
    # the world pushes the slave back along its motion: 0.2 J into the network a tick
    for _ in range(3):
        _, dq = port.reference(Q, joint0(1.0), joint0(-2.0), None)
        assert dq[0] == 1.0
    assert port.outgoing[0] == pytest.approx(0.6)
    # free motion (no torque on the world) moves as the master does, owed or not
    _, dq = port.reference(Q, joint0(3.0), np.zeros(7), None)
    assert dq[0] == 3.0 and port.dissipated[0] == 0.0


def test_the_drift_is_given_back_while_energy_is_owed():
    port = TdpaReferencePort(DT, drift_return=2.0)
    port.drift[0] = -0.1  # the reference lags the master's by 0.1 rad
    # no torque on the world: the return costs nothing, −γ δ = 0.2 rad/s
    q, dq = port.reference(Q, np.zeros(7), np.zeros(7), None)
    assert dq[0] == pytest.approx(0.2)
    assert port.drift[0] == pytest.approx(-0.1 + 0.02) and q[0] == pytest.approx(-0.08)
    # pressing 1 N·m on the world with nothing owed: the return waits
    q, dq = port.reference(Q, np.zeros(7), joint0(1.0), None)
    assert dq[0] == 0.0 and port.drift[0] == pytest.approx(-0.08)


def test_an_allowance_is_the_observer_s_start_and_a_lost_packet_never_lowers_what_is_owed():
    port = TdpaReferencePort(DT, allowance=0.05)
    assert port.observed[0] == pytest.approx(0.05)
    port.reference(Q, np.zeros(7), np.zeros(7), joint0(0.5))
    port.reference(Q, np.zeros(7), np.zeros(7), joint0(0.4))  # overtaken: older
    assert port.observed[0] == pytest.approx(0.55)
    for bad in ({"allowance": -0.1}, {"allowance": float("nan")}, {"drift_return": -1.0}):
        with pytest.raises(ConfigError):
            TdpaReferencePort(DT, **bad)


def test_the_master_counts_the_exchange_through_k_tau():
    """A joule at the slave's port is k_τ J at the master's (Colgate 1991): the master sends
    its input energy over κ and books the slave's times κ."""
    master = TdpaPort(DT)
    master.set_power_scale(joint0(0.5) + np.r_[0.0, np.ones(6)])
    # the arm moves at 1 rad/s against −2 N·m: 0.2 J in, 0.4 J in the slave's joules
    master.account(joint0(-2.0), joint0(1.0))
    assert master.outgoing[0] == pytest.approx(0.4)
    tau = master.shape(joint0(10.0), joint0(1.0), joint0(0.3))  # the slave sent 0.3 J
    assert master.observed[0] == pytest.approx(0.15)
    assert tau[0] == pytest.approx(1.5)  # 0.15 J owed: 1.5 W at 1 rad/s
    assert isinstance(make_port("tdpa", 0.001, master=True), TdpaPort)
    assert isinstance(make_port("tdpa", 0.001), TdpaReferencePort)
