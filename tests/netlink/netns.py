"""Two "hosts" on one machine for the network tests: Linux network namespaces.

Each host is a namespace joined to the root namespace by a veth pair; the root side
holds the hosts' robots (franky-sim) and the relay that delays the link between the
hosts (``relay.py``; this kernel has no netem). nftables rules in a host's namespace
drop a share of its link's packets (``numgen random``). Everything made here is removed
on exit, also after a failure.

Needs root, ``ip`` (iproute2) and ``nft`` (nftables). Without them the tests skip and
say so; with ``HAPTWIN_REQUIRE_NETNS=1`` (as ``.ci/run`` sets) they fail instead.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from dataclasses import dataclass

import pytest

SETUP = "run as root with iproute2 and nftables installed (apt-get install -y iproute2 nftables)"


def require_netns() -> None:
    """Skip (or fail, with ``HAPTWIN_REQUIRE_NETNS=1``) unless namespaces can be made."""
    missing = [tool for tool in ("ip", "nft") if shutil.which(tool) is None]
    why = ""
    if os.geteuid() != 0:
        why = "network namespaces need root"
    elif missing:
        why = f"{' and '.join(missing)} not found"
    if why:
        message = f"{why}; to run the network tests: {SETUP}"
        if os.environ.get("HAPTWIN_REQUIRE_NETNS") == "1":
            pytest.fail(f"HAPTWIN_REQUIRE_NETNS=1 but {message}", pytrace=False)
        pytest.skip(message)


def sh(*args: str, ns: str | None = None, check: bool = True) -> subprocess.CompletedProcess:
    """Run a command (in namespace ``ns``), bounded in time."""
    cmd = ["ip", "netns", "exec", ns, *args] if ns else list(args)
    return subprocess.run(cmd, check=check, capture_output=True, text=True, timeout=20)


@dataclass(frozen=True)
class Host:
    """One namespace: its name, its address, and the root side's address on its veth."""

    ns: str
    address: str
    gateway: str


@contextlib.contextmanager
def two_hosts(tag: str | None = None):
    """Namespaces ``htw<tag>m`` (10.77.1.1) and ``htw<tag>s`` (10.77.2.1), each reaching
    the root namespace at 10.77.1.2 and 10.77.2.2; yields ``{"master": Host, "slave":
    Host}``."""
    require_netns()
    tag = tag if tag is not None else str(os.getpid() % 10000)
    hosts = {
        role: Host(f"htw{tag}{role[0]}", f"10.77.{i}.1", f"10.77.{i}.2")
        for i, role in ((1, "master"), (2, "slave"))
    }
    made_ns, made_links = [], []
    try:
        for host in hosts.values():
            inside, outside = f"{host.ns}i", f"{host.ns}o"
            sh("ip", "netns", "add", host.ns)
            made_ns.append(host.ns)
            sh("ip", "link", "add", outside, "type", "veth", "peer", "name", inside)
            made_links.append(outside)
            sh("ip", "link", "set", inside, "netns", host.ns)
            sh("ip", "addr", "add", f"{host.gateway}/24", "dev", outside)
            sh("ip", "link", "set", outside, "up")
            sh("ip", "addr", "add", f"{host.address}/24", "dev", inside, ns=host.ns)
            sh("ip", "link", "set", inside, "up", ns=host.ns)
            sh("ip", "link", "set", "lo", "up", ns=host.ns)
            sh("ip", "route", "add", "default", "via", host.gateway, ns=host.ns)
        yield hosts
    finally:
        for link in made_links:
            sh("ip", "link", "del", link, check=False)
        for ns in made_ns:
            sh("ip", "netns", "del", ns, check=False)


def drop_share(host: Host, percent: int, port: int, direction: str) -> None:
    """Drop ``percent`` % of the TCP packets ``host`` sends to (``direction="dport"``) or
    from (``"sport"``) ``port``: seeded by nothing, as a real network's losses are."""
    if not 0 <= percent <= 100:
        raise ValueError("percent must be in [0, 100]")
    sh("nft", "add", "table", "inet", "htw", ns=host.ns)
    sh(
        "nft", "add", "chain", "inet", "htw", "out",
        "{ type filter hook output priority 0; policy accept; }", ns=host.ns,
    )  # fmt: skip
    rule = f"tcp {direction} {port} numgen random mod 100 < {percent} counter drop"
    sh("nft", "add", "rule", "inet", "htw", "out", *rule.split(), ns=host.ns)


def dropped(host: Host) -> int:
    """Packets the host's drop rule has dropped so far."""
    out = sh("nft", "list", "chain", "inet", "htw", "out", ns=host.ns).stdout
    for line in out.splitlines():
        if "counter packets" in line:
            return int(line.split("counter packets")[1].split()[0])
    return 0
