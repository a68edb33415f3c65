"""The simulated link changed live (``cmd.SetLink``): the sides run on the new link, the
arms align again, a latched stop stays latched, and a refused change changes nothing."""

import math

import numpy as np
import pytest

from haptwin.control.arm.safety import Fault
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.lab_link import Phase
from haptwin.control.ipc.layout import field
from haptwin.errors import HaptwinError
from haptwin.sim.operator import CORRECTION_GAIN
from haptwin.sim.session import SimSession


@pytest.fixture
def session():
    s = SimSession(calibrate=False)
    for _ in range(50):
        s.tick()
    return s


def test_the_sides_run_on_the_new_link_and_measure_its_delay(session):
    reply = session.apply(cmd.SetLink(delay_ms=40.0, passivity="tdpa"))
    assert reply == {"link": {"delay_ms": 40.0, "jitter_ms": 0.0, "loss": 0.0, "passivity": "tdpa"}}
    assert session.link_status() == reply["link"]
    row = session.tick()
    assert Phase(int(field(row, "phase_s"))) is Phase.ALIGN  # aligns again, as after a reset
    for _ in range(300):
        row = session.tick()
    # each receiving side measures what the link does: 40 ticks of 1 ms, nothing lost
    assert field(row, "link_delay_m") == pytest.approx(0.040)
    assert field(row, "link_delay_s") == pytest.approx(0.040)
    assert field(row, "link_loss_m") == 0.0
    assert session.pair.master.port is not None  # tdpa on both sides


def test_the_simulated_person_corrects_more_slowly_through_a_long_round_trip(session):
    assert session.operator.correction_gain == CORRECTION_GAIN  # no link delay
    session.apply(cmd.SetLink(delay_ms=500.0, jitter_ms=20.0, loss=0.05, passivity="two-layer"))
    # (π/2 − π/4) / 1 s: a 45° margin over the 1 s round trip
    assert session.operator.correction_gain == pytest.approx(math.pi / 4)
    session.apply(cmd.SetLink(delay_ms=0.0, passivity="off"))
    assert session.operator.correction_gain == CORRECTION_GAIN
    session.apply(cmd.SetLink())  # back to no delay, passivity off
    for _ in range(20):
        row = session.tick()
    assert field(row, "link_delay_m") == 0.0 and session.pair.master.port is None


def test_a_latched_stop_stays_latched_across_a_new_link(session):
    session.apply(cmd.EStop())
    session.apply(cmd.SetLink(delay_ms=10.0))
    assert Fault.ESTOP in session.pair.master.safety.faults
    assert Fault.ESTOP in session.pair.slave.safety.faults
    for _ in range(50):
        row = session.tick()
    assert np.all(np.abs(field(row, "tau_cmd_m")) < 5.0)  # still the damped stop
    session.apply(cmd.Reset())  # only a reset clears it
    assert not session.pair.master.safety.faults
    assert session.link_status()["delay_ms"] == 10.0  # the reset keeps the link


@pytest.mark.parametrize(
    "values, what",
    [
        ({"delay_ms": -1.0}, "link.delay_s"),
        ({"delay_ms": 5000.0}, "link.delay_s"),
        ({"jitter_ms": float("nan")}, "link"),
        ({"loss": 0.9}, "link.loss"),
        ({"passivity": "magic"}, "passivity"),
    ],
)
def test_a_bad_link_is_refused_when_built(values, what):
    with pytest.raises(HaptwinError, match=what):
        cmd.SetLink(**values)


def test_a_new_link_is_refused_while_a_trial_is_armed_and_nothing_changes(session):
    session.arm_trial()
    teleop, before = session.pair, session.link_status()
    with pytest.raises(HaptwinError, match="stop it first"):
        session.apply(cmd.SetLink(delay_ms=50.0))
    assert session.pair is teleop and session.link_status() == before
