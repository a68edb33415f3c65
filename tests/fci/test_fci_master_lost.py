"""A new lab on the same robots (a restart of haptwin), then the master's process killed."""

import os
import signal
import time

import numpy as np
import pytest

from haptwin.control.ipc.layout import field
from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.lab_supervisor import LabSupervisor
from tests.fci.lab_steps import couple, franky_lab
from tests.fci.test_fci import (
    FRANKY_SIM_LOST_S,
    NEUTRAL_Q,
    TAU_MAX,
    faults,
    franky_sim_process,
    wait_for,
    why,
)

pytestmark = [pytest.mark.fci, pytest.mark.chaos]


def test_killing_the_master_process_stops_the_slave_safely(robot):
    config = franky_lab(
        "127.0.0.1",
        "127.0.0.2",
        startup=StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=FRANKY_SIM_LOST_S),
    )
    lab = LabSupervisor(franky_sim_process(), config)
    lab.start()
    try:
        assert couple(lab, 60), why(lab)
        slave = lab.reader("slave")
        os.kill(lab.processes["master"].pid, signal.SIGKILL)
        lab.processes["master"].join(5)
        assert wait_for(lambda: "stale_packet" in faults(lab)["slave"], 1.0), why(lab)
        assert lab.reader().ring is lab.rings["slave"]  # the console now reads the slave's
        time.sleep(1.0)
        rows = slave.poll()
        assert lab.processes["slave"].is_alive()
        assert np.max(np.abs(field(rows[-1], "dq_s"))) < 0.05
        tau = field(rows, "tau_cmd_s")
        assert np.all(np.abs(tau) <= TAU_MAX + 1e-9)
        assert np.max(np.abs(np.diff(tau, axis=0))) <= 1.0 + 1e-9
    finally:
        lab.stop()
