"""``haptwin up`` as a real process for the tests that stop it and start it again."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from tests.ports import free_port

TOKEN = "restart-test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


class UpProcess:
    """One ``haptwin up --data <data>``; ``prefix`` runs it inside another command
    (``nsenter``: another mount namespace)."""

    def __init__(self, data: Path, prefix: tuple[str, ...] = (), timeout: float = 900) -> None:
        self.port = free_port()
        self.log = tempfile.TemporaryFile("w+")  # noqa: SIM115 - closed in stop
        self.proc = subprocess.Popen(
            [
                *prefix,
                sys.executable,
                "-m",
                "haptwin.cli.main",
                "up",
                "--port",
                str(self.port),
                "--view-port",
                str(free_port()),
                "--token",
                TOKEN,
                "--overrun",
                "report",
                "--data",
                str(data),
            ],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
        )
        self.url = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + timeout
        while True:
            try:
                if httpx.get(f"{self.url}/api/health", headers=AUTH, timeout=2).status_code:
                    break
            except httpx.HTTPError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop(signal.SIGKILL)
                raise RuntimeError(f"haptwin up did not start: {self.output()}")
            time.sleep(0.3)

    def output(self) -> str:
        self.log.seek(0)
        return self.log.read()

    def call(self, method: str, path: str, body: dict | None = None) -> httpx.Response:
        return httpx.request(method, self.url + path, headers=AUTH, json=body, timeout=30)

    def ok(self, method: str, path: str, body: dict | None = None) -> dict:
        r = self.call(method, path, body)
        if r.status_code >= 300:
            state = self.call("GET", "/api/state").json()
            faults = {k: state.get(k) for k in ("faults_m", "faults_s", "trial_state")}
            raise AssertionError((r.status_code, r.text, faults, self.output()[-3000:]))
        return r.json()

    def wait(self, predicate, what: str, timeout: float = 120.0, every: float = 0.3):
        """Poll ``predicate()`` until it returns something true; its value."""
        deadline = time.monotonic() + timeout
        while True:
            value = predicate()
            if value:
                return value
            assert time.monotonic() < deadline, f"{what} within {timeout} s"
            time.sleep(every)

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 60) -> int:
        """Send ``sig`` and wait for the process (and its control process) to end."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait(10)
        return code

    def close(self) -> None:
        self.stop(signal.SIGKILL)
        self.log.close()
