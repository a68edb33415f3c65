"""A latched stop and the ways an arm process ends, against franky-sim (``pytest -m fci``).

One lab of its own: with the e-stop latched, what could move an arm is a 409 naming
it; then Ctrl-C's SIGINT and a SIGTERM, one to each arm's process, and each ramps its
arm into the damped stop before it exits, as its telemetry ring shows.
"""

from __future__ import annotations

import os
import signal
import time

import pytest

from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.lab_supervisor import LabSupervisor
from tests.fci.lab_steps import couple, franky_lab
from tests.fci.test_fci import (
    FRANKY_SIM_LOST_S,
    NEUTRAL_Q,
    faults,
    franky_sim_process,
    wait_for,
    why,
)
from tests.server.stop_paths import assert_damped_stop_ramp

pytestmark = pytest.mark.fci


@pytest.fixture(scope="module")
def lab(robot):
    config = franky_lab(
        "127.0.0.1",
        "127.0.0.2",
        startup=StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=FRANKY_SIM_LOST_S),
    )
    supervisor = LabSupervisor(franky_sim_process(), config)
    supervisor.start()
    yield supervisor
    supervisor.stop()


def test_a_latched_stop_refuses_what_could_move_an_arm_until_reset(lab):
    from fastapi.testclient import TestClient

    from haptwin.server.app import create_app

    assert couple(lab, 60), why(lab)
    client = TestClient(create_app(lab, "tok"))
    auth = {"Authorization": "Bearer tok"}
    assert client.post("/api/estop", headers=auth).status_code == 200
    assert wait_for(lambda: all("estop" in f for f in faults(lab).values()), 2.0), faults(lab)
    time.sleep(0.2)
    # Each arm latches the e-stop, and may also see the other stop first (peer_fault).
    held = {f for arm in faults(lab).values() for f in arm}
    for method, path, body in (
        ("post", "/api/trials", {}),
        ("put", "/api/hand", {"x": 0.5, "y": -0.3, "z": 0.2}),
        ("put", "/api/autopilot", {"on": True}),
    ):
        r = getattr(client, method)(path, json=body, headers=auth)
        assert r.status_code == 409, (path, r.text)
        assert set(r.json()["latched"]) == held and "reset first" in r.json()["detail"]
    assert set(client.get("/api/health", headers=auth).json()["latched"]) == held
    time.sleep(0.5)
    assert all("estop" in f for f in faults(lab).values())  # still latched
    assert client.post("/api/reset", headers=auth).status_code == 200
    assert wait_for(lambda: faults(lab) == {"master": [], "slave": []}, 2.0), faults(lab)
    assert couple(lab, 30), why(lab)  # the align walk after the reset, confirmed
    r = client.post("/api/trials", json={}, headers=auth)  # no stop latched: it arms
    assert r.status_code == 201, r.text
    assert client.post("/api/trials/current/stop", headers=auth).status_code == 200


def test_sigint_and_sigterm_each_ramp_an_arm_to_the_damped_stop_before_exit(lab, capfd):
    assert couple(lab, 30), why(lab)
    readers = {role: lab.reader(role) for role in ("master", "slave")}
    time.sleep(0.5)
    os.kill(lab.processes["master"].pid, signal.SIGINT)  # what Ctrl-C sends each of them
    os.kill(lab.processes["slave"].pid, signal.SIGTERM)
    for proc in lab.processes.values():
        proc.join(15)
    rows = {role: reader.poll() for role, reader in readers.items()}
    assert {r: p.exitcode for r, p in lab.processes.items()} == {"master": 0, "slave": 0}
    # The damped stop against the robot's own velocity reading: within 0.5 N·m, as the
    # e-stop test in test_fci holds it.
    assert_damped_stop_ramp(rows["master"], sides=("m",), atol=0.5)
    assert_damped_stop_ramp(rows["slave"], sides=("s",), atol=0.5)
    err = capfd.readouterr().err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
