"""A real control process: commands in, telemetry out, a reader that dies.

One control process serves this module; ``test_control_lifecycle`` starts its own, one
at a time (each loop spins on a core at real-time priority: two at once would starve a
2-core machine).
"""

import multiprocessing as mp
import os
import signal
import time

import numpy as np
import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import CONDITION_CODES, FAULT_BITS, TrialState, field, unbits
from haptwin.control.ipc.ring import TelemetryReader, TelemetryRing
from haptwin.errors import ConfigError
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import CommandRejected, ControlSupervisor


@pytest.fixture(scope="module")
def sup():
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    supervisor.start()
    yield supervisor
    supervisor.stop()


def wait_rows(reader, seconds=0.15):
    time.sleep(seconds)
    rows = reader.poll()
    assert len(rows) > 0
    return rows


def test_telemetry_flows_at_1khz(sup):
    """Every tick's row, each 1 ms of the loop's time after the last, and paced: no more
    rows than 1 kHz of wall clock gives (a loaded machine may give fewer, so the wall
    clock sets no lower bound)."""
    reader = sup.reader()
    rows = wait_rows(reader, 0.5)
    ticks = field(rows, "tick")
    assert np.all(np.diff(ticks) == 1)  # every tick, none skipped
    assert np.allclose(np.diff(field(rows, "t")), 0.001)
    assert len(rows) < 750  # paced at 1 kHz, not run as fast as it can
    assert reader.lost == 0


def test_condition_and_weights_change_through_commands(sup):
    reader = sup.reader()
    sup.send(cmd.SetCondition("position"))
    sup.send(cmd.SetWeights(real=0.5, virtual=0.25))
    rows = wait_rows(reader, 0.8)
    last = rows[-1]
    assert CONDITION_CODES[int(field(last, "condition"))] == "position"
    assert field(last, "w_real") == pytest.approx(0.5)
    assert field(last, "w_virtual") == pytest.approx(0.25)
    # The weights ramped, never stepped.
    assert np.max(np.abs(np.diff(field(rows, "w_real")))) <= 0.002 + 1e-12


def test_obstacles_move_and_the_layout_version_follows(sup):
    reader = sup.reader()
    before = field(wait_rows(reader)[-1], "layout_version")
    reply = sup.send(cmd.MoveObstacle("obstacle_1", 0.66, -0.02))
    assert reply.data["layout_version"] == before + 1
    sup.send(cmd.AddObstacle("extra", 0.40, 0.10))
    sup.send(cmd.RemoveObstacle("extra"))
    assert field(wait_rows(reader)[-1], "layout_version") == before + 3


def test_an_obstacle_change_is_in_force_from_the_tick_its_reply_names(sup):
    reader = sup.reader()
    reply = sup.send(cmd.MoveObstacle("obstacle_1", 0.67, -0.05))
    applied = reply.data["tick"]
    rows = wait_rows(reader, 0.2)
    version = reply.data["layout_version"]
    ticks, versions = field(rows, "tick"), field(rows, "layout_version")
    assert np.all(versions[ticks >= applied] == version)  # the next tick already uses it
    assert np.all(versions[ticks < applied] == version - 1)
    sup.send(cmd.MoveObstacle("obstacle_1", 0.68, -0.06))


def test_an_invalid_command_is_answered_with_an_error_and_changes_nothing(sup):
    reader = sup.reader()
    sup.send(cmd.SetCondition("torque"))
    version = field(wait_rows(reader)[-1], "layout_version")
    with pytest.raises(CommandRejected, match="overlaps the start_hole"):
        sup.send(cmd.MoveObstacle("obstacle_2", 0.50, -0.30))
    with pytest.raises(CommandRejected, match="no obstacle named 'ghost'"):
        sup.send(cmd.RemoveObstacle("ghost"))
    with pytest.raises(CommandRejected, match="no trial is running"):
        sup.send(cmd.StopTrial())
    with pytest.raises(ConfigError):  # refused before it is even sent
        cmd.SetWeights(real=7, virtual=1)
    last = wait_rows(reader)[-1]
    assert field(last, "layout_version") == version
    assert CONDITION_CODES[int(field(last, "condition"))] == "torque"


def test_estop_latches_and_reset_clears_it(sup):
    reader = sup.reader()
    sup.send(cmd.EStop())
    last = wait_rows(reader, 0.3)[-1]
    assert "estop" in unbits(field(last, "faults_m"), FAULT_BITS), unbits(
        field(last, "faults_m"), FAULT_BITS
    )
    assert "estop" in unbits(field(last, "faults_s"), FAULT_BITS)
    sup.send(cmd.Reset())
    last = wait_rows(reader)[-1]
    assert field(last, "faults_m") == 0 and field(last, "faults_s") == 0


def test_a_trial_with_the_autopilot_starts_and_runs(sup):
    reader = sup.reader()
    reply = sup.send(cmd.StartTrial(participant_seed=1))
    assert reply.data["trial_id"] >= 1
    # the peg leaves the start hole after a second or two of the loop's time, which a
    # loaded machine's wall clock may stretch: wait on the loop's telemetry, not the clock
    states: set[int] = set()
    deadline = time.monotonic() + 30.0
    while TrialState.RUNNING not in states and time.monotonic() < deadline:
        states |= set(field(wait_rows(reader, 0.5), "trial_state").astype(int))
    assert TrialState.RUNNING in states, sup.send(cmd.GetTrial()).data  # the peg left
    sup.send(cmd.StopTrial())
    assert field(wait_rows(reader)[-1], "trial_state") == TrialState.ABORTED
    assert sup.send(cmd.GetTrial()).data["reason"] == "stopped by the experimenter"
    sup.send(cmd.Reset())


def _reader_process(name, ready):
    ring = TelemetryRing.attach(name)
    reader = TelemetryReader(ring)
    ready.set()
    while True:
        reader.poll()
        time.sleep(1 / 60)


def test_killing_a_reader_leaves_the_loop_unaffected(sup):
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    proc = ctx.Process(target=_reader_process, args=(sup.ring.name, ready), daemon=True)
    proc.start()
    assert ready.wait(30)
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGKILL)
    proc.join(5)
    reader = sup.reader()
    rows = wait_rows(reader, 0.5)
    assert np.all(np.diff(field(rows, "tick")) == 1)
    # The reader's death latches nothing.
    assert not unbits(field(rows[-1], "faults_m"), FAULT_BITS)
    assert not unbits(field(rows[-1], "faults_s"), FAULT_BITS)
    assert sup.alive


def _send_together(sup, *commands, timeout=5.0):
    """Send ``commands`` back to back, as a busy console may; their replies in the order
    they came."""
    with sup._lock:
        ids = []
        for k, command in enumerate(commands):
            ids.append(10_000 + k)
            sup._commands.send(cmd.Envelope(ids[-1], command))
        got = []
        deadline = time.monotonic() + timeout
        while len(got) < len(ids) and time.monotonic() < deadline:
            if sup._replies.poll(0.01):
                reply = sup._replies.recv()
                if reply.id in ids:
                    got.append(reply)
    assert len(got) == len(ids), got
    return got


def test_commands_behind_a_trial_start_wait_for_it(sup):
    sup.send(cmd.Reset())
    start, condition = _send_together(
        sup,
        cmd.StartTrial(participant_seed=0, autopilot=True),
        cmd.SetCondition("position"),
    )
    assert start.ok and start.id < condition.id  # answered in order
    assert condition.ok and condition.data["tick"] >= start.data["tick"]
    assert sup.send(cmd.GetTrial()).data["state"] in ("armed", "running")
    sup.send(cmd.StopTrial("test over"))
    sup.send(cmd.SetCondition("none"))
    sup.send(cmd.Reset())


def test_an_estop_during_a_trial_start_cancels_it_and_latches(sup):
    sup.send(cmd.Reset())
    before = sup.send(cmd.GetTrial()).data
    start, estop = sorted(
        _send_together(sup, cmd.StartTrial(participant_seed=0, autopilot=True), cmd.EStop()),
        key=lambda r: r.id,
    )
    # The E-STOP, a few µs behind, acts at once: it cancels the rebuild under way, or the
    # start, still waiting, is then refused by the latched stop. On a loaded machine the
    # sender may be preempted between the two, and the start finish first: the stop then
    # ends the trial it armed, which never runs on.
    assert estop.ok
    after = sup.send(cmd.GetTrial()).data
    if start.ok:
        assert after["trial_id"] == start.data["trial_id"] and after["state"] == "aborted"
    else:
        assert "E-STOP" in start.error or "estop latched" in start.error, start
        assert after["state"] == before["state"] != "armed"  # no trial started
    assert any("estop" in name for name in after["latched"]), after
    reader = sup.reader()
    rows = wait_rows(reader)
    assert "estop" in unbits(int(field(rows[-1], "faults_m")), FAULT_BITS)
    sup.send(cmd.Reset())
