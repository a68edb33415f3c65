"""Passivity on real-arm processes, against franky-sim (``pytest -m fci``).

The arm processes run the same energy accounting between their laws and their safety
stages as the simulation (``control.link.passivity``): here the two-layer tanks, over the
shared-memory link. Each arm's port energy travels in its record to the other arm and
reaches both telemetry rings.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import field
from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.lab_supervisor import LabSupervisor
from tests.fci.lab_steps import couple, franky_lab
from tests.fci.test_fci import FRANKY_SIM_LOST_S, NEUTRAL_Q, TAU_MAX, franky_sim_process, why

pytestmark = pytest.mark.fci


@pytest.fixture(scope="module")
def tank_lab(robot):
    config = franky_lab(
        "127.0.0.1",
        "127.0.0.2",
        startup=StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=FRANKY_SIM_LOST_S),
    )
    supervisor = LabSupervisor(franky_sim_process(passivity="two-layer"), config)
    supervisor.start()
    yield supervisor
    supervisor.stop()


def test_passivity_tanks_run_on_real_arm_processes_under_torque_coupling(tank_lab):
    assert couple(tank_lab, 60), why(tank_lab)
    assert tank_lab.send(cmd.SetCondition("torque")).ok
    master, slave = tank_lab.reader("master"), tank_lab.reader("slave")
    master.poll(), slave.poll()
    time.sleep(3.0)
    rows = {"master": master.poll(), "slave": slave.poll()}
    for role, own in (("master", "m"), ("slave", "s")):
        r = rows[role]
        assert len(r) > 100, role
        assert not np.any(field(r, f"faults_{own}")), why(tank_lab)
        tau = field(r, f"tau_cmd_{own}")
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= TAU_MAX + 1e-9)
        for side in ("m", "s"):  # each ring shows both arms' tanks
            level = field(r, f"energy_obs_{side}")
            assert np.all(np.isfinite(level)) and np.all(level >= -0.01), (role, side)
            assert np.any(level != 0.0), (role, side)  # a tank, not the zeros of "off"
    m = rows["master"]
    assert np.all(field(m, "condition")[-100:] == 2)
    assert np.max(np.abs(field(m, "q_m") - field(m, "q_s"))[-100:]) < 0.05  # still coupled
