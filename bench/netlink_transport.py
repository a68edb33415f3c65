"""What the network link's transport adds: one-way delay and loss at 1 kHz, nothing
dropped on purpose (issue 17).

Two probes (``tests/netlink/peer_probe.py``) exchange lab-link records at 1 kHz over
Zenoh TCP, each measuring the other's: half the round trip of each new record [ms] as
percentiles, and the share of records lost. Paths: ``loopback`` (both in this
namespace, 127.0.0.1) and ``netns`` (two network namespaces joined through veth pairs
and the root namespace's routing, as two hosts; needs root, iproute2 and nftables).
``delay_ms`` takes the other's record once per tick, as the arm processes do, so up to
one tick of each side's wait is part of the round trip; ``clock_delay_ms`` polls every
50 µs between the sends and subtracts the sender's clock from the arrival (one machine:
one clock), which is the transport's own one-way delay. ``publish_us`` is what each send
cost the sending loop [µs].

Usage: ``python bench/netlink_transport.py [--seconds 10] [--paths loopback,netns] --json``
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PROBE = ROOT / "tests" / "netlink" / "peer_probe.py"
KEY = "e1" * 32


def _probes(commands: list[list[str]], timeout: float) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, text=True, env=env) for c in commands]
    return [json.loads(p.communicate(timeout=timeout)[0].strip().splitlines()[-1]) for p in procs]


def _probe(role: str, end: str, endpoint: str, seconds: float) -> list[str]:
    return [sys.executable, str(PROBE), "--role", role, f"--{end}", endpoint]  + [
        "--key", KEY, "--seconds", str(seconds), "--poll-us", "50"
    ]  # fmt: skip


def loopback(seconds: float, port: int = 27447) -> list[dict]:
    ep = f"tcp/127.0.0.1:{port}"
    return _probes(
        [_probe("master", "listen", ep, seconds), _probe("slave", "connect", ep, seconds)],
        seconds + 60,
    )


def netns(seconds: float, port: int = 27447) -> list[dict]:
    from tests.netlink.netns import two_hosts

    forward = pathlib.Path("/proc/sys/net/ipv4/ip_forward")
    before = forward.read_text().strip()
    forward.write_text("1")  # the root namespace routes between the two hosts
    try:
        with two_hosts("b") as hosts:
            m, s = hosts["master"], hosts["slave"]
            ep = f"tcp/{m.address}:{port}"
            inside = [
                ["ip", "netns", "exec", m.ns, *_probe("master", "listen", ep, seconds)],
                ["ip", "netns", "exec", s.ns, *_probe("slave", "connect", ep, seconds)],
            ]
            return _probes(inside, seconds + 60)
    finally:
        forward.write_text(before)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--paths", default="loopback,netns")
    p.add_argument("--json", action="store_true", help="print JSON (the only output)")
    args = p.parse_args()
    runs = {"loopback": loopback, "netns": netns}
    out = {"rate_hz": 1000, "seconds": args.seconds, "paths": {}}
    for path in args.paths.split(","):
        out["paths"][path] = {r["role"]: r for r in runs[path](args.seconds)}
    print(json.dumps(out, indent=None if args.json else 2))


if __name__ == "__main__":
    main()
