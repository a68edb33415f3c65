"""Both arms over libfranka's real network protocol, against franky-sim (``pytest -m fci``).

One lab for the module, in this order: start-up to coupling, each condition for 5 s in
torque control, e-stop and an operator's reset, then the slave's process killed.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import time

import numpy as np
import pytest

from haptwin.control.config import CouplingConfig, SafetyConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import FAULT_BITS, field, unbits
from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.process import ProcessConfig
from tests.fci.lab_steps import couple, faults, franky_lab, phases, wait_for

pytestmark = pytest.mark.fci

TAU_MAX = np.array(SafetyConfig().limits.tau_max)
#: Lowest tick rate [Hz] accepted from the simulated robot: franky-sim steps both arms
#: in one Python loop paced by time.sleep, 500-900 Hz here, 100-300 Hz when the two
#: cores are busy (a real arm runs at 1 kHz). Whatever its rate, our loop must take
#: every state the robot sends (``KEEP_UP``).
MIN_RATE_HZ = 80.0
#: Share of the robot's ticks (its own clock) for which our process ran a tick. In a full
#: run (CI's variables, both workers busy before the serial phase) the slave's process
#: once took 96.8 % of franky-sim's states in 5 s (2166 of 2238), while alone both take
#: all but a few; a real arm's process runs on a CPU of its own.
KEEP_UP = 0.95
#: The lab's neutral pose [rad]. franky-sim's arms stand on its floor, where the task's
#: neutral pose (peg in the start hole on a table 10 cm below the base) would put the
#: hand on the floor: this one holds the TCP 0.28 m above the base, as a lab file would
#: for its own table. franky_robot.py starts the arms 0.3 rad away from it.
NEUTRAL_Q = (-0.3, 0.0, 0.0, -2.2, 0.0, 2.2, 0.5)
#: The lost-command watch against franky-sim [s]: it runs at 550–730 Hz on a shared
#: 2-core machine, whose 26–40 ms stalls are stretches of lost commands that a real-time
#: robot does not see. Real arms keep the 15 ms default (``tests/control/test_arm_watch.py``).
FRANKY_SIM_LOST_S = 0.1
#: The stale-packet watchdog against franky-sim [s], for the same reason: one arm
#: process stalled 21 ms there while franky-sim went on serving the other arm, which
#: latched ``stale_packet`` right after coupling. Real arms keep the 20 ms default
#: (``tests/control/test_arm_loop.py``).
FRANKY_SIM_WATCHDOG_S = 0.1


def franky_sim_process(**kwargs) -> ProcessConfig:
    """The arm processes' configuration against franky-sim: ``FRANKY_SIM_WATCHDOG_S``."""
    coupling = CouplingConfig()
    safety = dataclasses.replace(coupling.safety, watchdog_s=FRANKY_SIM_WATCHDOG_S)
    return ProcessConfig(coupling=dataclasses.replace(coupling, safety=safety), **kwargs)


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


def why(lab) -> dict[str, tuple]:
    """Each arm's phase, faults and the reason its process gave (for failure messages)."""
    arms = lab.status()["arms"]
    return {
        r: (a.get("phase"), a.get("faults"), a.get("reason"), a.get("rate_hz"))
        for r, a in arms.items()
    }


def test_both_arms_connect_move_to_neutral_align_and_couple(lab):
    info = lab.arm_info
    assert info["master"]["robot"] == info["slave"]["robot"] == "fr3"
    # franky-sim's model answers g(q) = 0: the lab names ours, the difference is reported.
    assert info["slave"]["gravity"] == "haptwin" and info["slave"]["gravity_diff_nm"] > 6
    # run without real time (allow_no_rt), and said so: the drivers, and the console's
    # status that shows it in red
    assert all("NOT enforced" in a["realtime"] for a in info.values())
    assert all(a["realtime_enforced"] is False for a in info.values())
    assert lab.status()["realtime_enforced"] is False
    assert all(len(a["tau_offset_nm"]) == 7 for a in info.values())  # measured at rest
    assert couple(lab, 60), why(lab)
    assert faults(lab) == {"master": [], "slave": []}
    row = lab.reader().latest()
    assert np.max(np.abs(field(row, "q_m") - field(row, "q_s"))) < 0.03
    assert np.max(np.abs(field(row, "q_m") - NEUTRAL_Q)) < 0.05  # both moved to neutral


@pytest.mark.parametrize("condition", ["none", "position", "torque"])
def test_each_condition_runs_in_torque_control_with_telemetry_and_commands(lab, condition):
    assert set(phases(lab).values()) == {"coupled"}, why(lab)
    reply = lab.send(cmd.SetCondition(condition))
    assert reply.ok
    master, slave = lab.reader("master"), lab.reader("slave")
    before = lab.status()["arms"]
    start = time.monotonic()
    time.sleep(5.0)
    elapsed = time.monotonic() - start
    rows = {"master": master.poll(), "slave": slave.poll()}
    status = lab.status()["arms"]
    for role in ("master", "slave"):
        ticks = status[role]["tick"] - before[role]["tick"]
        robot_ticks = 1000 * (status[role]["robot_time"] - before[role]["robot_time"])
        assert ticks >= KEEP_UP * robot_ticks, f"{role}: {ticks} ticks for {robot_ticks:.0f}"
    for role, own in (("master", "m"), ("slave", "s")):
        r = rows[role]
        assert len(r) >= MIN_RATE_HZ * elapsed, f"{role}: {len(r) / elapsed:.0f} Hz"
        assert np.all(np.diff(field(r, "tick")) == 1)  # telemetry of every tick
        tau = field(r, f"tau_cmd_{own}")
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= TAU_MAX + 1e-9)
        assert np.max(np.abs(np.diff(tau, axis=0))) <= 1.0 + 1e-9  # 1 N·m per tick
        assert not np.any(field(r, f"faults_{own}")), unbits(
            field(r[-1], f"faults_{own}"), FAULT_BITS
        )
        assert status[role]["mode"] == "move" and status[role]["phase"] == "coupled"
        assert status[role]["command_success_rate"] >= 0.9
    m = rows["master"]
    assert np.all(field(m, "condition")[-100:] == ["none", "position", "torque"].index(condition))
    # The slave follows the master: the coupling runs in both directions over the link.
    assert np.max(np.abs(field(m, "q_m") - field(m, "q_s"))) < 0.05
    rates = {role: status[role]["rate_hz"] for role in ("master", "slave")}
    compute = {
        role: np.percentile(field(rows[role], "compute_us"), [50, 99]).round(0).tolist()
        for role in ("master", "slave")
    }
    gaps = {role: int(np.sum(field(rows[role], "lateness_us") > 1000)) for role in rows}
    print(
        f"\n{condition}: tick rate {rates} Hz, compute p50/p99 {compute} µs, "
        f"ticks > 2 ms apart {gaps}, success rate "
        f"{[status[r]['command_success_rate'] for r in ('master', 'slave')]}"
    )


def test_estop_stops_both_arms_shows_in_the_console_and_only_a_reset_recovers(lab):
    from fastapi.testclient import TestClient

    from haptwin.server.app import create_app

    client = TestClient(create_app(lab, "tok"))
    auth = {"Authorization": "Bearer tok"}
    assert client.post("/api/estop", headers=auth).status_code == 200
    assert wait_for(lambda: all("estop" in f for f in faults(lab).values()), 2.0), faults(lab)
    shown = client.get("/api/state", headers=auth).json()
    assert "estop" in shown["faults"]["master"] and "estop" in shown["faults"]["slave"]
    health = client.get("/api/health", headers=auth).json()["control"]["arms"]
    assert health["slave"]["phase"] == "coupled" and "estop" in health["slave"]["faults"]
    time.sleep(1.0)
    row = lab.reader().latest()
    for own in ("m", "s"):
        assert np.max(np.abs(field(row, f"dq_{own}"))) < 0.05  # damped to rest
        damping = np.array(SafetyConfig().stop_damping)
        assert np.allclose(
            field(row, f"tau_cmd_{own}"), -damping * field(row, f"dq_{own}"), atol=0.5
        )
    time.sleep(0.5)
    assert all("estop" in f for f in faults(lab).values())  # latched, no recovery by itself
    assert client.post("/api/reset", headers=auth).status_code == 200
    assert wait_for(lambda: faults(lab) == {"master": [], "slave": []}, 2.0), faults(lab)
    assert couple(lab, 30), why(lab)


def _pause(pid: int, seconds: float, group: bool = False) -> None:
    """Stop process ``pid`` (or its process group) for ``seconds`` of wall clock."""
    send = os.killpg if group else os.kill
    send(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        send(pid, signal.SIGCONT)


def test_the_watchdog_counts_the_robots_milliseconds_not_the_wall_clocks(lab, robot):
    assert couple(lab, 60), why(lab)
    assert faults(lab) == {"master": [], "slave": []}, why(lab)
    # franky-sim stops for 300 ms of wall clock: the robots' clock stops with it, so no
    # record ages on it and nothing latches (a wall-clock watchdog would have).
    _pause(robot.pid, 0.3, group=True)
    time.sleep(0.5)
    assert faults(lab) == {"master": [], "slave": []}, why(lab)
    # The master's process stops for 500 ms while the robots go on: the slave's robot
    # clock counts those milliseconds without news (franky-sim's clock runs slower than
    # the wall's on a loaded machine: 188 of 300 ms once), past the watchdog.
    _pause(lab.processes["master"].pid, 0.5)
    assert wait_for(lambda: "stale_packet" in faults(lab)["slave"], 2.0), why(lab)
    reason = lab.status()["arms"]["slave"]["reason"]
    assert "no news from the master arm" in reason and "robot's clock" in reason, reason
    # The reason rounds to whole milliseconds: an age just past 100 ms reads "100 ms".
    waited_ms = float(reason.split(" for ")[1].split(" ms")[0])
    assert waited_ms >= 1000 * FRANKY_SIM_WATCHDOG_S, reason
    # The master stops too (the slave's stop; at times its own lost-command watch as well,
    # from its first state after the pause): let every latch land before the reset.
    assert wait_for(lambda: faults(lab)["master"] != [], 2.0), why(lab)
    time.sleep(0.5)
    # One reset recovers both arms.
    lab.send(cmd.Reset())
    assert wait_for(lambda: faults(lab) == {"master": [], "slave": []}, 5.0), why(lab)
    assert couple(lab, 60), why(lab)


def test_killing_one_arm_process_stops_the_other_safely(lab):
    assert couple(lab, 60), why(lab)
    master = lab.reader("master")
    os.kill(lab.processes["slave"].pid, signal.SIGKILL)
    lab.processes["slave"].join(5)
    assert wait_for(lambda: "stale_packet" in faults(lab)["master"], 1.0), faults(lab)
    time.sleep(1.0)
    rows = master.poll()
    assert lab.processes["master"].is_alive()  # it stays, holding its arm stopped
    last = rows[-1]
    assert np.max(np.abs(field(last, "dq_m"))) < 0.05
    assert np.all(np.abs(field(rows, "tau_cmd_m")) <= TAU_MAX + 1e-9)
    assert np.max(np.abs(np.diff(field(rows, "tau_cmd_m"), axis=0))) <= 1.0 + 1e-9
    assert math.isfinite(float(np.sum(field(rows, "tau_cmd_m"))))
