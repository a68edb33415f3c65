"""Every way ``haptwin up`` ends stops the arms with the damped-stop ramp first.

Each test starts the console as a terminal does (its own process group), moves the
master with the operator's hand, ends it one way, and reads the control process's
telemetry ring from outside (it outlives the console's removal of it here): the last
rows must be the damped-stop ramp (``stop_paths.assert_damped_stop_ramp``).
"""

import os
import signal
import time

import numpy as np
import pytest

from haptwin.control.ipc.layout import FAULT_BITS, field, unbits
from haptwin.control.ipc.ring import TelemetryReader
from tests.server.stop_paths import Console, assert_damped_stop_ramp, attach, wait_exited

# Runs alone, after the other tests (tests/xdist_phases.py):
# a live console's heartbeat and stop signals: late beside another test (server_lost).
pytestmark = pytest.mark.alone


def _group(sig):
    return lambda console: os.killpg(console.proc.pid, sig)


def _console(sig):
    return lambda console: os.kill(console.proc.pid, sig)


def _rows_before_the_signal(reader: TelemetryReader, timeout: float = 5.0) -> np.ndarray:
    """At least one published row: the loop ran before the ending was sent."""
    deadline = time.monotonic() + timeout
    rows = reader.poll()
    while len(rows) == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
        rows = reader.poll()
    assert len(rows) > 0, "the loop published nothing"
    return rows


ENDINGS = {
    # Ctrl-C in the terminal: SIGINT to the console and to the control process.
    "ctrl-c to the group": _group(signal.SIGINT),
    "sigterm to the group": _group(signal.SIGTERM),
    # uvicorn re-raises SIGTERM after its shutdown: the console must stop the arms first.
    "sigterm to the console": _console(signal.SIGTERM),
    # The console dies: the control process's command pipe breaks.
    "the console killed": _console(signal.SIGKILL),
}


@pytest.mark.slow
@pytest.mark.parametrize("ending", list(ENDINGS))
def test_every_ending_ramps_the_arms_to_the_damped_stop_before_exit(tmp_path, ending):
    console = Console(tmp_path)
    ring = None
    try:
        health = console.wait_up()
        ring = attach(health["control"]["ring"])
        reader = TelemetryReader(ring)
        code, reply = console.call("PUT", "/api/hand", {"x": 0.45, "y": -0.25, "z": 0.25})
        assert code == 200, reply
        before = _rows_before_the_signal(reader)
        ENDINGS[ending](console)
        returncode, out = console.wait_exit()
        wait_exited(ring)
        # The signal can reach the loop before it publishes another row: the rows read
        # before it sending are the "before" of the ramp (ticks stay contiguous).
        rows = np.concatenate([before[-50:], reader.poll()])
    finally:
        if console.proc.poll() is None:
            os.killpg(console.proc.pid, signal.SIGKILL)
    assert_damped_stop_ramp(rows)
    assert "Traceback" not in out, out
    last = set(unbits(field(rows[-1], "faults_m"), FAULT_BITS))
    if ending == "the console killed":
        assert returncode == -signal.SIGKILL
        assert "server_lost" in last  # the broken pipe says the console is gone
    else:
        assert returncode == 0, out
        assert "stopping the arms" in out
    ring.close()
