"""Helpers for the stop-path tests: a console run as the operator runs it, its telemetry
read from outside, and the damped-stop ramp found in that telemetry."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.error
import urllib.request
from multiprocessing import resource_tracker
from pathlib import Path

import numpy as np

from haptwin.control.config import SafetyConfig
from haptwin.control.ipc.layout import FAULT_BITS, field
from haptwin.control.ipc.ring import ProcessState, TelemetryRing
from haptwin.runtime.process import STOP_TICKS
from tests.ports import free_port

TOKEN = "stop-path-token"
ESTOP = 1 << FAULT_BITS.index("estop")
DAMPING = np.asarray(SafetyConfig().stop_damping)
TAU_MAX = np.asarray(SafetyConfig().limits.tau_max)


class Console:
    """``haptwin up`` in a process group of its own, as a terminal starts it."""

    def __init__(self, data: Path, config: Path | None = None) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        args = [sys.executable, "-m", "haptwin.cli.main", "up", "--port", str(self.port)]
        args += ["--view-port", str(free_port()), "--token", TOKEN, "--data", str(data)]
        if config is None:
            args += ["--overrun", "report"]  # the functional tests' machine is shared
        else:
            args += ["--config", str(config)]
        self.proc = subprocess.Popen(
            args,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )

    def call(self, method: str, path: str, body: dict | None = None) -> tuple[int, dict]:
        data = json.dumps(body).encode() if body is not None else None
        request = urllib.request.Request(
            self.url + path,
            data=data,
            method=method,
            headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
        )
        try:
            with urllib.request.urlopen(request, timeout=10) as response:
                return response.status, json.loads(response.read() or b"{}")
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read() or b"{}")

    def wait_up(self, timeout: float = 180.0) -> dict:
        """Wait until the API answers; returns ``/api/health``."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                code, health = self.call("GET", "/api/health")
                if code == 200:
                    return health
            except OSError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.proc.kill()
                raise RuntimeError(f"haptwin up did not start: {self.proc.stdout.read()}")
            time.sleep(0.3)

    def wait_exit(self, timeout: float = 60.0) -> tuple[int, str]:
        """The console's exit code and everything it printed."""
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
            out, _ = self.proc.communicate(timeout=10)
            raise AssertionError(f"haptwin up did not end: {out}") from None
        return self.proc.returncode, out


def attach(name: str) -> TelemetryRing:
    """Map a ring another process owns, and keep reading it after that process removed
    it (this process's resource tracker must not remove it a second time)."""
    ring = TelemetryRing.attach(name)
    resource_tracker.unregister(ring.shm._name, "shared_memory")
    return ring


def wait_exited(ring: TelemetryRing, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while ring.state != ProcessState.EXITED:
        assert time.monotonic() < deadline, f"the loop did not exit: {ring.state}"
        time.sleep(0.05)


def assert_damped_stop_ramp(
    rows: np.ndarray, sides: tuple[str, ...] = ("m", "s"), atol: float = 0.05
) -> None:
    """The last rows before the loop exited are the damped-stop ramp: the e-stop latched
    on each side for at least ``STOP_TICKS`` ticks, every tick published, the command
    within the limits and ramping (≤ 1 N·m per tick), and at the end equal to the damped
    stop -D·q̇ within ``atol`` N·m per joint."""
    assert len(rows) > STOP_TICKS, len(rows)
    ticks = field(rows, "tick")
    assert np.all(np.diff(ticks) == 1), "a tick is missing from the telemetry"
    for own in sides:
        stopped = (field(rows, f"faults_{own}").astype(int) & ESTOP) != 0
        first = int(np.argmax(stopped))
        assert stopped[first] and np.all(stopped[first:]), f"{own}: no e-stop at the end"
        assert first > 0, f"{own}: stopped before the signal"
        assert len(rows) - first >= STOP_TICKS, f"{own}: ramp of {len(rows) - first} ticks"
        tau = field(rows[first - 1 :], f"tau_cmd_{own}")
        assert np.all(np.abs(tau) <= TAU_MAX + 1e-9)
        assert np.max(np.abs(np.diff(tau, axis=0))) <= 1.0 + 1e-9  # a ramp, never a step
        last = rows[-1]
        target = -DAMPING * field(last, f"dq_{own}")
        assert np.max(np.abs(field(last, f"tau_cmd_{own}") - target)) < atol
        # The distance to the damped stop shrinks over the ramp (it was not already there).
        gap = np.max(np.abs(tau + DAMPING * field(rows[first - 1 :], f"dq_{own}")), axis=1)
        assert gap[-1] <= gap[0] + 1e-9
