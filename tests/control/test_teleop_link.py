"""Both sides over the seeded link: the watchdog counts from the link's delay, and the
receivers' measures reach the telemetry row."""

import numpy as np
import pytest

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.safety import Fault
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.layout import INDEX, WIDTH
from haptwin.control.link.delay import LinkConfig
from haptwin.control.link.teleop import Teleoperation
from haptwin.control.model import ArmModel

DT = 0.001
Q0 = np.array([-0.3, 0.3, -0.3, -2.3, 0.2, 2.6, 0.0])


@pytest.fixture(scope="module")
def model():
    return ArmModel(tool_offset=0.09)


def resting(model, t):
    p, r = model.ee_pose(Q0)
    return ArmState(t, Q0.copy(), np.zeros(7), model.gravity(Q0), np.zeros(7), p, r)


def run(model, link, ticks, passivity="off"):
    teleop = Teleoperation(model, model, CouplingConfig(), DT, link=link, passivity=passivity)
    out = None
    for k in range(ticks):
        out = teleop.tick(resting(model, k * DT), resting(model, k * DT), k * DT)
    return teleop, out


def test_a_delayed_link_does_not_trip_the_watchdog_and_is_measured(model):
    teleop, out = run(model, LinkConfig(delay_s=0.05, jitter_s=0.002, loss=0.05, seed=3), 600)
    assert Fault.STALE_PACKET not in out.master.faults + out.slave.faults
    row = np.zeros(WIDTH)
    teleop.write_link_telemetry(row)
    for side in ("m", "s"):
        assert 0.05 - 0.006 - 1e-9 <= row[INDEX[f"link_delay_{side}"]] <= 0.05 + 0.006 + 1e-9
        assert 0.0 < row[INDEX[f"link_jitter_{side}"]] < 0.006
        assert 0.0 < row[INDEX[f"link_loss_{side}"]] < 0.15


def test_without_the_link_setting_the_same_delay_would_be_stale(model):
    teleop, out = run(model, None, 5)
    assert teleop.config.safety.watchdog_s == CouplingConfig().safety.watchdog_s
    delayed, _ = run(model, LinkConfig(delay_s=0.05), 1)
    assert delayed.config.safety.watchdog_s == pytest.approx(0.07)


@pytest.mark.parametrize("passivity", ["tdpa", "two-layer"])
def test_each_ports_energy_reaches_the_row_and_travels_in_the_packets(model, passivity):
    teleop, _ = run(model, LinkConfig(delay_s=0.01), 50, passivity)
    row = np.zeros(WIDTH)
    teleop.write_link_telemetry(row)
    for side, port in (("m", teleop.master.port), ("s", teleop.slave.port)):
        start = INDEX[f"energy_obs_{side}"]
        assert np.array_equal(row[start : start + 7], port.observed)
        start = INDEX[f"energy_diss_{side}"]
        assert np.array_equal(row[start : start + 7], port.dissipated)
    # the slave's latest packet from the master carries the master port's energy
    assert teleop.to_slave.latest().energy is not None
    if passivity == "two-layer":  # the tanks start at their desired level
        assert (row[INDEX["energy_obs_m"] : INDEX["energy_obs_m"] + 7] > 0.09).all()
