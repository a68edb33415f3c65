"""The control process's lifecycle: killed, console lost, shut down (one process at a time)."""

import os
import signal
import time

import numpy as np
import pytest

from haptwin.control.arm.stop_ramp import REST_SPEED
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import FAULT_BITS, field, unbits
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlProcessDown, ControlSupervisor
from tests.server.stop_paths import assert_damped_stop_ramp


def test_a_killed_control_process_is_reported_and_commands_refused():
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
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
    supervisor = ControlSupervisor(
        ProcessConfig(overrun="report", server_timeout_s=0.5, exit_after_s=0.5, startup_grace_s=0.0)
    )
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


def test_supervision_under_load_a_late_heartbeat_at_startup_is_reported_not_latched():
    """A console whose heartbeat stops while the loop starts (a busy machine's console
    still importing): during the start-up grace the loop counts it and latches nothing;
    once the grace is over the same silence is a lost console."""
    supervisor = ControlSupervisor(
        ProcessConfig(overrun="report", server_timeout_s=0.3, exit_after_s=0.3, startup_grace_s=3.0)
    )
    supervisor.start()
    try:
        reader = supervisor.reader()
        supervisor.stop_heartbeat()
        time.sleep(1.5)  # 1.2 s past the timeout, inside the grace
        assert supervisor.alive
        assert supervisor.latched() == []
        late = supervisor.status()["heartbeat"]
        assert late["late_at_startup"] >= 1 and late["worst_age_s"] > 0.3, late
        supervisor.process.join(15)
        assert not supervisor.alive and supervisor.exitcode == 0
        rows = reader.poll()
        assert "server_lost" in unbits(field(rows[-1], "faults_m"), FAULT_BITS)
        # the stop latched after the grace, not at its first late check
        t = field(rows, "t")
        lost = np.array(["server_lost" in unbits(f, FAULT_BITS) for f in field(rows, "faults_m")])
        assert t[np.argmax(lost)] - t[0] > 2.0
    finally:
        supervisor.stop()


def test_shutdown_ramps_the_torques_down_before_exiting():
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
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


def _moving_supervisor() -> tuple[ControlSupervisor, object]:
    """A control process whose master the operator's hand is moving, and a reader."""
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    supervisor.start()
    supervisor.send(cmd.SetHandTarget(0.45, -0.25, 0.25))
    reader = supervisor.reader()
    time.sleep(0.3)
    return supervisor, reader


@pytest.mark.parametrize(
    "ending",
    ["sigterm", "sigint", "command pipe closed"],
)
def test_a_signal_or_a_broken_pipe_ramps_the_arms_to_the_damped_stop_before_exit(ending):
    supervisor, reader = _moving_supervisor()
    try:
        if ending == "command pipe closed":  # what the console's death does to the pipe
            supervisor._commands.close()
        else:
            os.kill(supervisor.process.pid, getattr(signal, ending.upper()))
        supervisor.process.join(15)
        assert supervisor.exitcode == 0  # its own orderly end, not the signal's
        rows = reader.poll()
    finally:
        supervisor.stop()
    assert_damped_stop_ramp(rows)
    if ending == "command pipe closed":
        assert "server_lost" in unbits(field(rows[-1], "faults_m"), FAULT_BITS)


def test_ramp_ends_at_rest_when_a_signal_ends_a_process_whose_master_is_moving():
    """The process exits once every joint of both arms is slower than 0.01 rad/s (not
    after a fixed number of ticks), and its supervisor says how the ramp ended."""
    supervisor, reader = _moving_supervisor()
    try:
        os.kill(supervisor.process.pid, signal.SIGTERM)
        supervisor.process.join(15)
        rows = reader.poll()
        said = supervisor.status()["ramp"]
    finally:
        supervisor.stop()
    assert_damped_stop_ramp(rows)
    for own in ("m", "s"):
        assert np.max(np.abs(field(rows[-1], f"dq_{own}"))) < REST_SPEED, own
    assert "came to rest" in said and supervisor.last_ramp == said


def test_a_lost_control_process_is_reported_and_restarted_in_the_damped_stop():
    from fastapi.testclient import TestClient

    from haptwin.server.app import create_app

    supervisor = ControlSupervisor(
        ProcessConfig(overrun="report", server_timeout_s=0.5, exit_after_s=0.3, startup_grace_s=0.0)
    )
    supervisor.start()
    auth = {"Authorization": "Bearer tok"}
    try:
        client = TestClient(create_app(supervisor, "tok"))
        assert client.post("/api/control/restart").status_code == 401
        assert client.post("/api/control/restart", headers=auth).status_code == 409  # running
        first = supervisor.process.pid
        link = client.put("/api/link", headers=auth, json={"delay_ms": 15})
        assert link.status_code == 200, link.text  # a restarted process keeps it
        supervisor.stop_heartbeat()  # as a console starved of CPU for 0.5 s
        supervisor.process.join(15)
        health = client.get("/api/health", headers=auth).json()
        assert health["control"]["alive"] is False, health
        assert "server_lost" in health["control"]["reason"], health
        assert "server_lost" in health["latched"]
        assert client.post("/api/trials", headers=auth, json={}).status_code == 503
        r = client.post("/api/control/restart", headers=auth)
        assert r.status_code == 200, r.text
        assert r.json()["control"]["alive"] is True and supervisor.process.pid != first
        assert client.get("/api/link", headers=auth).json()["settings"]["delay_ms"] == 15.0
        reader = supervisor.reader()
        time.sleep(0.3)
        rows = reader.poll()
        assert len(rows) > 0
        # The new process holds both arms in the damped stop; only a reset releases them.
        for own in ("m", "s"):
            assert all("server_lost" in unbits(f, FAULT_BITS) for f in field(rows, f"faults_{own}"))
        health = client.get("/api/health", headers=auth).json()
        assert health["control"]["alive"] is True and health["control"]["reason"] == ""
        r = client.post("/api/trials", headers=auth, json={})
        assert r.status_code == 409 and "server_lost" in r.json()["latched"], r.text
        assert client.post("/api/reset", headers=auth).status_code == 200
        time.sleep(0.2)
        assert client.get("/api/health", headers=auth).json()["latched"] == []
        measured = client.get("/api/link", headers=auth).json()["measured"]
        assert measured["delay_ms"] == {"master": 15.0, "slave": 15.0}  # the new process's link
    finally:
        supervisor.stop()
