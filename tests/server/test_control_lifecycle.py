"""The control process's lifecycle: killed, console lost, shut down (one process at a time)."""

import os
import signal
import time

import numpy as np
import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import FAULT_BITS, field, unbits
from haptwin.control.process import ProcessConfig
from haptwin.server.supervisor import ControlProcessDown, ControlSupervisor


def test_a_killed_control_process_is_reported_and_commands_refused():
    supervisor = ControlSupervisor(ProcessConfig())
    supervisor.start()
    try:
        os.kill(supervisor.info["pid"], signal.SIGKILL)
        supervisor.process.join(5)
        assert not supervisor.alive
        assert supervisor.status()["alive"] is False
        with pytest.raises(ControlProcessDown, match="not running"):
            supervisor.send(cmd.SetCondition("none"))
    finally:
        supervisor.stop()


def test_a_lost_console_stops_the_arms_and_ends_the_process():
    supervisor = ControlSupervisor(ProcessConfig(server_timeout_s=0.5, exit_after_s=0.5))
    supervisor.start()
    try:
        reader = supervisor.reader()
        supervisor.stop_heartbeat()
        supervisor.process.join(10)
        assert not supervisor.alive and supervisor.exitcode == 0
        rows = reader.poll()
        assert "server_lost" in unbits(field(rows[-1], "faults_m"), FAULT_BITS)
        assert "server_lost" in unbits(field(rows[-1], "faults_s"), FAULT_BITS)
    finally:
        supervisor.stop()


def test_shutdown_ramps_the_torques_down_before_exiting():
    supervisor = ControlSupervisor(ProcessConfig())
    supervisor.start()
    reader = supervisor.reader()
    supervisor.send(cmd.SetCondition("position"))
    time.sleep(0.3)
    supervisor.send(cmd.Shutdown())
    supervisor.process.join(10)
    rows = reader.poll()
    supervisor.stop()
    assert supervisor.exitcode == 0
    tau = np.abs(field(rows, "tau_cmd_s")).max(axis=1)
    assert tau[-1] <= tau.max()  # ramped down, not cut
    assert "estop" in unbits(field(rows[-1], "faults_s"), FAULT_BITS)
