"""The master's telemetry row carries its trial, as the simulation's row does."""

import numpy as np
import pytest

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, Phase
from haptwin.control.ipc.layout import WIDTH, TrialState, field
from haptwin.control.lab_config import StartupConfig
from haptwin.control.model import ArmModel
from haptwin.runtime.lab_telemetry import fill_row
from haptwin.task.layout import TaskLayout
from haptwin.task.trial import Trial

NEUTRAL = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])


class FakeDriver:
    name = "fake"

    def __init__(self, model):
        self.model = model


@pytest.fixture(scope="module")
def loop():
    return ArmLoop("master", FakeDriver(ArmModel()), CouplingConfig(), StartupConfig(), NEUTRAL)


def test_the_row_carries_the_trials_state_id_fine_flag_and_layout_version(loop):
    own = np.zeros(RECORD_WIDTH)
    own[RECORD["time"]], own[RECORD["tick"]] = 12.5, 42
    trial = Trial.for_layout(TaskLayout())
    trial.arm(0.0)
    trial.step(0.1, np.array([0.50, -0.30, -0.03]))  # above the start hole's rim
    row = fill_row(np.full(WIDTH, -7.0), loop, own, None, 3, trial)
    assert TrialState(int(field(row, "trial_state"))) is TrialState.RUNNING
    assert (field(row, "trial_id"), field(row, "fine")) == (1.0, 1.0)
    assert (field(row, "layout_version"), field(row, "t"), field(row, "tick")) == (3, 12.5, 42)
    trial.step(0.2, np.array([0.50, 0.00, 0.00]))  # midway: gross
    fill_row(row, loop, own, None, 3, trial)
    assert field(row, "fine") == 0.0


def test_without_a_trial_its_columns_are_left_alone(loop):
    row = fill_row(np.zeros(WIDTH), loop, np.zeros(RECORD_WIDTH), None, 0)
    assert (field(row, "trial_state"), field(row, "trial_id"), field(row, "fine")) == (0, 0, 0)


def test_each_arms_phase_reaches_the_row_from_its_record(loop):
    own, peer = np.zeros(RECORD_WIDTH), np.zeros(RECORD_WIDTH)
    own[RECORD["phase"]], peer[RECORD["phase"]] = Phase.COUPLED, Phase.ALIGN
    row = fill_row(np.zeros(WIDTH), loop, own, peer, 0)
    assert (Phase(int(field(row, "phase_m"))), Phase(int(field(row, "phase_s")))) == (
        Phase.COUPLED,
        Phase.ALIGN,
    )


def test_saturation_of_a_real_slave_reaches_its_record_and_the_master_s_row(loop):
    from haptwin.control.arm.arm_record import fill_record
    from haptwin.control.arm.arm_state import ArmState

    model = ArmModel()
    slave = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    slave._enter(Phase.COUPLED, 0.0)  # coupled (its reference starts anew)
    record, z = np.zeros(RECORD_WIDTH), np.zeros(7)
    fast = np.array([3.0, 0, 0, 0, 0, 0, 0])  # the master's joint 1, beyond 2 rad/s
    for k in range(1, 6):
        t = k * 1e-3
        still = ArmState(t, NEUTRAL, z, model.gravity(NEUTRAL), z, np.zeros(3), np.eye(3))
        master = np.zeros(RECORD_WIDTH)
        master[RECORD["time"]], master[RECORD["tick"]] = t, k
        master[RECORD["phase"]] = Phase.COUPLED
        master[RECORD["q"]], master[RECORD["dq"]] = NEUTRAL + fast * t, fast
        tau = slave.step(still, master, t)
        fill_record(record, slave, still, tau, k, 1000.0)
    assert record[RECORD["saturation"]] == 3  # velocity and acceleration, no contact
    assert record[RECORD["saturation_count"]] == 5
    row = fill_row(np.zeros(WIDTH), loop, np.zeros(RECORD_WIDTH), record, 0)  # the master's
    assert (field(row, "saturation_s"), field(row, "saturation_count_s")) == (3, 5)


def test_each_ends_link_refusals_reach_the_row_and_the_consoles_state_by_reason(loop):
    from haptwin.control.ipc.link_session import LinkEnd
    from haptwin.runtime.arm_process import write_link_stats
    from haptwin.server.state_view import row_state

    end = LinkEnd("master", bytes(range(32)))
    assert not end.accept(b"")  # malformed
    for message in LinkEnd("slave", bytes(32)).outgoing(np.zeros(RECORD_WIDTH)):
        assert not end.accept(message)  # a hello signed with another key
    own = write_link_stats(np.zeros(RECORD_WIDTH), end)
    peer = np.zeros(RECORD_WIDTH)
    peer[RECORD["link_refused"]] = [0, 0, 50, 3]  # the slave's end, in its record
    row = fill_row(np.zeros(WIDTH), loop, own, peer, 0)
    assert list(field(row, "link_refused_m")) == [1, 1, 0, 0]
    refused = row_state(row)["link"]["refused"]
    assert refused["master"] == {
        "malformed": 1,
        "bad_signature": 1,
        "other_session": 0,
        "replayed": 0,
    }
    assert refused["slave"] == {
        "malformed": 0,
        "bad_signature": 0,
        "other_session": 50,
        "replayed": 3,
    }
