"""Two arm processes against fake FR3s that raise as pylibfranka raises, and abort
their process where libfranka's C++ would terminate it (``fake_site/pylibfranka``):
a reflex on the destructor path, and a Franka Hand that drops the peg mid-trial."""

from __future__ import annotations

import dataclasses
import pathlib
import sys
import time

import numpy as np
import pytest

from haptwin.control.config import CouplingConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.lab_config import ArmSpec, LabConfig, StartupConfig
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.process import ProcessConfig

FAKE_SITE = pathlib.Path(__file__).with_name("fake_site")
#: Where both fake arms stand: the lab's neutral pose, so no start-up motion is needed.
NEUTRAL_Q = (-0.3, 0.0, 0.0, -2.2, 0.0, 2.2, 0.5)
#: The slave's robot aborts its torque control after this many reads (~0.3 s).
REFLEX_AFTER = 300
#: Watchdog and lost-command watch [s], their largest allowed: each fake robot's clock
#: runs on its own process's reads, so a process the loaded 2-core machine stalls ages
#: the other's record (franky-sim's arms share one clock, fakes do not).
LOOSE_S = 1.0


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def fake_lab(monkeypatch, hand: bool = False, **env: str) -> LabSupervisor:
    """Both arm processes on fake FR3s standing at ``NEUTRAL_Q``; ``env``: the fake's
    script (``fake_site/pylibfranka``); ``hand``: a Franka Hand on the slave."""
    monkeypatch.syspath_prepend(str(FAKE_SITE))  # the spawned processes get this path
    monkeypatch.delitem(sys.modules, "pylibfranka", raising=False)
    monkeypatch.setenv("HAPTWIN_FAKE_Q", ",".join(map(str, NEUTRAL_Q)))
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    startup = StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=LOOSE_S)
    config = LabConfig(
        ArmSpec("fr3", "10.0.0.2", gravity="haptwin"),  # the fake's model: all zeros
        ArmSpec("fr3", "10.0.0.3", gravity="haptwin", hand=hand),
        startup=startup,
        allow_no_rt=True,
    )
    coupling = CouplingConfig()
    safety = dataclasses.replace(coupling.safety, watchdog_s=LOOSE_S)
    process = ProcessConfig(coupling=dataclasses.replace(coupling, safety=safety))
    supervisor = LabSupervisor(process, config)
    supervisor.start(timeout=300)  # a loaded 2-core machine takes minutes to spawn both
    return supervisor


@pytest.fixture
def lab(monkeypatch):
    supervisor = fake_lab(monkeypatch, HAPTWIN_FAKE_REFLEX=f"10.0.0.3:{REFLEX_AFTER}")
    yield supervisor
    supervisor.stop()
    monkeypatch.delitem(sys.modules, "pylibfranka", raising=False)


def test_reflex_in_destructor_path_leaves_the_process_up_latched_with_libfranka_s_words(lab):
    slave = lab.processes["slave"]

    def arm(role: str) -> dict:
        return lab.status()["arms"][role]

    assert wait_for(lambda: "arm_fault" in arm("slave").get("faults", []), 30), lab.status()
    time.sleep(0.5)  # long past the moment a destructor's throw would have ended it
    assert slave.is_alive() and slave.exitcode is None
    reason = arm("slave")["reason"]
    assert "motion aborted by reflex" in reason and "joint_reflex" in reason, reason
    assert "peer_fault" in arm("master")["faults"]  # the master stopped with it
    lab.send(cmd.Reset())  # automaticErrorRecovery, then torque control again
    assert wait_for(
        lambda: arm("slave").get("faults") == [] and arm("master").get("faults") == [], 10
    ), lab.status()
    assert wait_for(lambda: arm("slave").get("mode") == "move", 5), lab.status()
    assert slave.is_alive() and arm("slave")["reason"] == ""


def test_a_grasp_lost_mid_trial_latches_grasp_lost_and_aborts_it_with_its_rows_kept(
    monkeypatch, tmp_path
):
    from fastapi.testclient import TestClient

    from haptwin.server.app import create_app
    from haptwin.study.trial_log import read_log
    from haptwin.task.trial_state import TrialState
    from tests.fci.lab_steps import couple

    drop = tmp_path / "dropped"
    lab = fake_lab(monkeypatch, hand=True, HAPTWIN_FAKE_DROP=str(drop))
    app = create_app(lab, "tok", data_dir=tmp_path / "data")
    auth = {"Authorization": "Bearer tok"}
    try:
        assert lab.arm_info["slave"]["grasp_width_mm"] == 20.0  # checked before start-up
        with TestClient(app) as client:
            for _ in range(3):  # a stall of this loaded machine may trip the watchdog
                assert couple(lab, 90), lab.status()
                r = client.post("/api/trials", json={}, headers=auth)
                if r.status_code != 409 or "grasp_lost" in r.text:
                    break
                lab.send(cmd.Reset())
            assert r.status_code == 201, r.text
            trial = r.json()["id"]

            def info() -> dict:
                return client.get(f"/api/trials/{trial}", headers=auth).json()

            assert wait_for(lambda: info()["state"] in ("armed", "running"), 10), info()
            time.sleep(0.5)  # rows of the live trial
            drop.touch()  # the hand lets go of the peg
            assert wait_for(lambda: info()["state"] == "aborted", 10), info()
            slave = lab.status()["arms"]["slave"]
            assert "grasp_lost" in slave["faults"]
            assert "no longer grasps the peg" in slave["reason"], slave
            assert wait_for(lambda: "parquet" in (info().get("files") or {}), 60), info()
            finished = info()
            assert "slave grasp_lost" in finished["reason"], finished
            columns, _ = read_log(finished["files"]["parquet"])
        states = columns["trial_state"]
        assert len(states) > 100  # the live trial's rows, kept
        assert states[-1] == TrialState.ABORTED  # the last row: the tick it aborted
        live = (TrialState.ARMED, TrialState.RUNNING)  # the fake's peg stands above the rim
        assert np.isin(states[:-1], live).all()
    finally:
        app.state.console.close()
        lab.stop()
        monkeypatch.delitem(sys.modules, "pylibfranka", raising=False)
