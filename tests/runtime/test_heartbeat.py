"""The console's heartbeat process (``runtime.heartbeat``): it beats while the console's
thread is starved, and stops at once when the console ends, however it ends."""

import os
import signal
import subprocess
import sys
import time

import pytest

from haptwin.control.ipc.ring import TelemetryRing
from haptwin.runtime.heartbeat import BEAT_S, HeartbeatProcess

# Runs alone, after the other tests (tests/xdist_phases.py):
# the heartbeat's timing while the console's thread is starved.
pytestmark = pytest.mark.alone


def _fresh(ring: TelemetryRing, within: float = 5.0) -> bool:
    """The heartbeat gets younger than 2 beats within ``within`` seconds."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        if ring.heartbeat_age() < 2 * BEAT_S:
            return True
        time.sleep(0.05)
    return False


def test_supervision_under_load_a_starved_console_still_beats_and_a_stopped_one_does_not():
    ring = TelemetryRing.create(capacity=16)
    heart = HeartbeatProcess([ring.heartbeat_word])
    try:
        assert heart.pulse()
        assert _fresh(ring)
        time.sleep(1.5)  # no pulse for 1.5 s: the console's thread is starved, not gone
        assert ring.heartbeat_age() < 2 * BEAT_S
        heart.stop()  # what a crashed console does: the beats end at once
        time.sleep(1.0)
        assert ring.heartbeat_age() > 0.9
    finally:
        heart.stop()
        ring.close()


CONSOLE = """
import sys, time
from haptwin.runtime.heartbeat import HeartbeatProcess
heart = HeartbeatProcess([(sys.argv[1], int(sys.argv[2]))])
heart.pulse()
print(heart.proc.pid, flush=True)
time.sleep(600)
"""


def test_supervision_under_load_a_console_killed_with_sigkill_stops_beating():
    ring = TelemetryRing.create(capacity=16)
    name, offset = ring.heartbeat_word
    console = subprocess.Popen(
        [sys.executable, "-c", CONSOLE, name, str(offset)], stdout=subprocess.PIPE, text=True
    )
    try:
        beater = int(console.stdout.readline())
        assert _fresh(ring, 30)
        console.send_signal(signal.SIGKILL)
        console.wait(10)
        time.sleep(1.0)
        assert ring.heartbeat_age() > 0.7
        try:
            os.kill(beater, 0)
            still = True
        except ProcessLookupError:
            still = False
        assert not still or _reaped_soon(beater)
    finally:
        console.kill()
        ring.close()


def _reaped_soon(pid: int) -> bool:
    """The heartbeat process has exited (a zombie until its new parent reaps it)."""
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().split()[2] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.1)
    return False
