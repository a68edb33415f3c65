"""Two hosts, one lab: ``haptwin up`` in each of two network namespaces, each with its
own simulated robot, the arm processes talking over Zenoh through a delaying relay and
nftables losses.

The master's host (10.77.1.1) and the slave's (10.77.2.1) each run the console and one
arm process; franky-sim serves both robots from the root namespace, at each host's
gateway. The slave's host reaches the master's only through the relay (10 ms one way
each direction, 2 ms jitter, seeded), and each host's nftables drop 1 % of its link's
packets. The test confirms each arm's start-up motions at its own host's console,
watches the coupling for 10 s with the measured delay in telemetry, then e-stops at the
master's console, is refused a reset at the slave's, and resets at the master's.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from tests.netlink.netns import drop_share, dropped, two_hosts

pytestmark = [pytest.mark.fci, pytest.mark.netns]

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RELAY = os.path.join(ROOT, "tests", "netlink", "relay.py")
TOKEN = "two-hosts-test-token"
KEY = "c3" * 32
MASTER_PORT, RELAY_PORT = 7447, 17447
DELAY_MS, JITTER_MS, LOSS_PERCENT = 10.0, 2.0, 1
#: The neutral pose of tests/fci (franky-sim's arms stand on its floor).
NEUTRAL_Q = [-0.3, 0.0, 0.0, -2.2, 0.0, 2.2, 0.5]


def lab_file(path, here: str, robots: dict[str, str], endpoint: str, listen: str) -> None:
    """One host's lab file: the same arms, its side of the link."""
    path.write_text(
        # joint torque coupling over a link that may be 300 ms slow runs on the tanks
        'passivity = "two-layer"\n'
        f'[master]\nrobot = "fr3"\naddress = "{robots["master"]}"\ngravity = "haptwin"\n'
        f'[slave]\nrobot = "fr3"\naddress = "{robots["slave"]}"\ngravity = "haptwin"\n'
        # franky-sim: no real-time machine needed, and its gravity model answers zeros
        f"[realtime]\nallow_no_rt = true\n"
        # franky-sim is not real time on a shared machine (see tests/fci/test_fci.py)
        f"[limits]\nwatchdog_s = 0.1\n"
        f"[startup]\nneutral_q = {NEUTRAL_Q}\nlost_command_s = 0.1\n"
        # TCP turns a lost packet into a resend: a late record, not a missing one; a
        # resend timed out (200 ms) must not stop the arms
        f'[link]\nhere = "{here}"\nendpoint = "{endpoint}"\nlisten = "{listen}"\n'
        f"max_delay_ms = 300\n"
    )


class Console:
    """One host's ``haptwin up``, through its REST API."""

    def __init__(self, ns: str, address: str, config, data, log) -> None:
        self.base = f"http://{address}:8000/api"
        env = {
            **os.environ,
            "HAPTWIN_TOKEN": TOKEN,
            "HAPTWIN_LINK_KEY": KEY,
            "PYTHONPATH": ROOT,
        }
        command = [sys.executable, "-m", "haptwin.cli.main", "up", "--config", str(config)]
        command += ["--host", address, "--data", str(data)]
        self.log = log
        self.proc = subprocess.Popen(
            ["ip", "netns", "exec", ns, *command],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )

    def call(self, method: str, path: str, timeout: float = 5.0) -> tuple[int, dict]:
        request = urllib.request.Request(
            self.base + path, method=method, headers={"Authorization": f"Bearer {TOKEN}"}
        )
        try:
            with urllib.request.urlopen(request, timeout=timeout) as reply:
                return reply.status, json.loads(reply.read() or b"{}")
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read() or b"{}")

    def arms(self) -> dict:
        code, body = self.call("GET", "/health")
        return body["control"]["arms"] if code == 200 else {}

    def up(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            try:
                if self.call("GET", "/health", timeout=2.0)[0] == 200:
                    return True
            except OSError:
                pass
            time.sleep(0.5)
        return False

    def stop(self) -> int | None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)  # the orderly stop: the damped ramp
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
                return None
        return self.proc.returncode


def _log(tmp_path, name: str) -> str:
    path = tmp_path / f"{name}.log"
    return path.read_text()[-3000:] if path.exists() else ""


def couple(consoles: dict[str, Console], timeout: float) -> bool:
    """Confirm each arm's start-up motions at its own host's console until both couple."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        arms = consoles["master"].arms()
        if arms and {a.get("phase") for a in arms.values()} == {"coupled"}:
            return True
        for role, console in consoles.items():
            motion = console.arms().get(role, {}).get("awaiting", "none")
            if motion != "none":
                console.call("POST", f"/confirm/{motion}")
        time.sleep(0.2)
    return False


def faults(console: Console) -> dict[str, list[str]]:
    return {role: arm.get("faults", []) for role, arm in console.arms().items()}


@pytest.fixture
def robots_at_the_gateways(tmp_path):
    """Both hosts, and franky-sim serving each host's robot at its gateway."""
    if importlib.util.find_spec("pylibfranka") is None:
        from tests.fci.conftest import _missing

        _missing("pylibfranka is not installed")
    from tests.fci.conftest import serving

    with two_hosts() as hosts:
        with serving((hosts["master"].gateway, hosts["slave"].gateway)):
            yield hosts


def test_two_hosts_couple_over_the_delayed_lossy_link(robots_at_the_gateways, tmp_path):
    hosts = robots_at_the_gateways
    m, s = hosts["master"], hosts["slave"]
    robots = {"master": m.gateway, "slave": s.gateway}
    relay = subprocess.Popen(
        [sys.executable, RELAY, "--listen", f"{s.gateway}:{RELAY_PORT}"]
        + ["--upstream", f"{m.address}:{MASTER_PORT}", "--delay-ms", str(DELAY_MS)]
        + ["--jitter-ms", str(JITTER_MS), "--seed", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    consoles: dict[str, Console] = {}
    logs = []
    try:
        assert relay.stdout.readline().startswith("READY")
        drop_share(s, LOSS_PERCENT, RELAY_PORT, "dport")
        drop_share(m, LOSS_PERCENT, MASTER_PORT, "sport")
        listen = f"tcp/{m.address}:{MASTER_PORT}"
        for role, host, endpoint in (
            ("master", m, listen),
            ("slave", s, f"tcp/{s.gateway}:{RELAY_PORT}"),
        ):
            config = tmp_path / f"{role}.toml"
            lab_file(config, role, robots, endpoint, listen)
            log = open(tmp_path / f"{role}.log", "w")  # noqa: SIM115 (closed below)
            logs.append(log)
            consoles[role] = Console(host.ns, host.address, config, tmp_path / role, log)
        for role, console in consoles.items():
            assert console.up(120), f"{role}: {_log(tmp_path, role)}"
        master, slave = consoles["master"], consoles["slave"]
        # each console sees the other host's arm as remote
        assert master.arms()["slave"].get("remote") and slave.arms()["master"].get("remote")
        assert couple(consoles, 90), (master.arms(), slave.arms(), _log(tmp_path, "slave"))

        # 10 s of coupling over the relay: no stop, and the delay measured
        delays = []
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            code, state = master.call("GET", "/state")
            assert code == 200
            delays.append((state["link"]["delay_ms"]["master"], state["link"]["delay_ms"]["slave"]))
            assert faults(master) == {"master": [], "slave": []}, master.arms()
            time.sleep(0.5)
        delays = np.array(delays)
        # half the round trip: the relay's 10 ms, plus ticks, resends and Python's relay
        assert np.all(delays[-5:] > DELAY_MS * 0.8), delays
        assert np.median(delays) < 5 * DELAY_MS, delays
        assert dropped(s) > 0 and dropped(m) > 0  # the losses were real

        # an e-stop at the master's console stops both arms; only the master's console
        # resets, and its reset reaches the slave's host
        assert master.call("POST", "/estop")[0] == 200
        assert _wait(lambda: all(faults(slave).get(r) for r in ("master", "slave")), 5.0)
        code, body = slave.call("POST", "/reset")
        assert code == 422 and "master's console" in body["detail"], body
        assert faults(slave)["slave"], "a refused reset cleared a stop"
        assert master.call("POST", "/reset")[0] == 200
        assert _wait(lambda: faults(slave) == {"master": [], "slave": []}, 10.0), slave.arms()
    finally:
        codes = {role: console.stop() for role, console in consoles.items()}
        relay.kill()
        relay.wait(5)
        for log in logs:
            log.close()
    assert codes == {"master": 0, "slave": 0}, codes


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return predicate()
