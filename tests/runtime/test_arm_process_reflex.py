"""Two arm processes against fake FR3s that raise as pylibfranka raises, and abort
their process where libfranka's C++ would terminate it (``fake_site/pylibfranka``)."""

from __future__ import annotations

import dataclasses
import pathlib
import sys
import time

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
#: Watchdog and lost-command watch [s] loose enough for a loaded 2-core machine.
LOOSE_S = 0.5


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


@pytest.fixture
def lab(monkeypatch):
    monkeypatch.syspath_prepend(str(FAKE_SITE))  # the spawned processes get this path
    monkeypatch.delitem(sys.modules, "pylibfranka", raising=False)
    monkeypatch.setenv("HAPTWIN_FAKE_Q", ",".join(map(str, NEUTRAL_Q)))
    monkeypatch.setenv("HAPTWIN_FAKE_REFLEX", f"10.0.0.3:{REFLEX_AFTER}")
    startup = StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=LOOSE_S)
    config = LabConfig(
        ArmSpec("fr3", "10.0.0.2", gravity="haptwin"),  # the fake's model: all zeros
        ArmSpec("fr3", "10.0.0.3", gravity="haptwin"),
        startup=startup,
        allow_no_rt=True,
    )
    coupling = CouplingConfig()
    safety = dataclasses.replace(coupling.safety, watchdog_s=LOOSE_S)
    process = ProcessConfig(coupling=dataclasses.replace(coupling, safety=safety))
    supervisor = LabSupervisor(process, config)
    supervisor.start()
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
