"""What a lab machine needs for 1 kHz torque control, checked, with how to fix each.

Required for real arms (``haptwin doctor --config`` and ``haptwin up --config`` refuse,
exit status 2, naming each one missing, unless ``--allow-no-rt`` is given):

- a real-time kernel: PREEMPT_RT (``/sys/kernel/realtime``), or a low-latency one (an
  Ubuntu ``-lowlatency`` kernel, or ``preempt=full`` on a ``PREEMPT_DYNAMIC`` kernel):
  libfranka under ``kEnforce`` refuses a kernel without real-time support;
- ``SCHED_FIFO`` rights (root, or an rtprio limit of 99, libfranka's priority);
- an unlimited memlock limit (root, or ``memlock unlimited``), for ``mlockall``;
- the ``performance`` CPU frequency governor on every CPU: another governor lowers the
  clock while the loop waits for the robot and stalls the next tick; a machine without
  cpufreq (a virtual machine) cannot show that it runs at a fixed clock.

Isolated CPUs are advice: they cost latency, not the connection.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path
from typing import Any

from haptwin.control.drivers.realtime_mode import ALLOW_FLAG

#: The rtprio libfranka asks for.
RTPRIO = 99

_LIMITS_FIX = (
    "as root: groupadd -f realtime; usermod -aG realtime $USER; add to "
    "/etc/security/limits.conf the lines '@realtime - rtprio 99' and "
    "'@realtime - memlock unlimited'; log in again"
)
_KERNEL_FIX = (
    "boot a PREEMPT_RT kernel (Ubuntu: sudo pro enable realtime-kernel, or build one as "
    "Franka's 'Setting up the real-time kernel' describes), or at least a lowlatency one "
    "(Ubuntu: apt install linux-lowlatency; or preempt=full on the kernel command line)"
)
_GOVERNOR_FIX = (
    "as root: cpupower frequency-set -g performance (or echo performance > "
    "/sys/devices/system/cpu/cpu*/cpufreq/scaling_governor); without cpufreq, load the "
    "CPU's frequency driver: real arms need a bare-metal machine"
)


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def _check(name: str, ok: bool, value: str, fix: str, required: bool) -> dict[str, Any]:
    return {"check": name, "ok": ok, "value": value, "fix": "" if ok else fix, "required": required}


def kernel_kind(version: str, release: str, flag: str | None, cmdline: str) -> str:
    """``"PREEMPT_RT"``, ``"lowlatency"`` or ``""`` (neither) for a kernel's
    ``uname -v``, ``uname -r``, ``/sys/kernel/realtime`` and ``/proc/cmdline``."""
    if flag == "1" or "PREEMPT_RT" in version:
        return "PREEMPT_RT"
    if "lowlatency" in release:
        return "lowlatency"
    if "PREEMPT_DYNAMIC" in version and "preempt=full" in cmdline.split():
        return "lowlatency"
    return ""


def realtime_checks(
    root: Path = Path("/"),
    kernel_version: str | None = None,
    getrlimit=resource.getrlimit,
    euid: int | None = None,
    kernel_release: str | None = None,
) -> list[dict[str, Any]]:
    """One entry per check: ``check``, ``ok``, ``value`` (what was found), ``fix`` (how,
    empty when ok) and ``required`` (False: advice). ``root`` and the other arguments
    stand in for the machine in tests."""
    sysfs = root / "sys"
    version = os.uname().version if kernel_version is None else kernel_version
    release = os.uname().release if kernel_release is None else kernel_release
    flag = _read(sysfs / "kernel" / "realtime")
    cmdline = _read(root / "proc" / "cmdline") or ""
    kind = kernel_kind(version, release, flag, cmdline)
    preempt = next((w for w in cmdline.split() if w.startswith("preempt=")), "")
    found = f"{release} {version}; /sys/kernel/realtime={flag or 'absent'}"
    checks = [
        _check(
            "real-time kernel",
            bool(kind),
            f"{kind}: {found}" if kind else f"{found}{'; ' + preempt if preempt else ''}",
            _KERNEL_FIX,
            True,
        )
    ]
    root_user = (os.geteuid() if euid is None else euid) == 0
    soft, _ = getrlimit(resource.RLIMIT_RTPRIO)
    rtprio_ok = root_user or soft == resource.RLIM_INFINITY or soft >= RTPRIO
    shown = "root" if root_user else f"rtprio limit {soft}"
    checks.append(_check("SCHED_FIFO rights", rtprio_ok, shown, _LIMITS_FIX, True))
    soft, _ = getrlimit(resource.RLIMIT_MEMLOCK)
    memlock_ok = root_user or soft == resource.RLIM_INFINITY
    shown = "root" if root_user else ("unlimited" if soft == resource.RLIM_INFINITY else str(soft))
    checks.append(_check("memlock limit", memlock_ok, shown, _LIMITS_FIX, True))
    cpus = sorted((sysfs / "devices" / "system" / "cpu").glob("cpu[0-9]*"))
    governors = {
        cpu.name: _read(cpu / "cpufreq" / "scaling_governor")
        for cpu in cpus
        if (cpu / "cpufreq" / "scaling_governor").exists()
    }
    slow = sorted(name for name, gov in governors.items() if gov != "performance")
    if not governors:
        value = "no cpufreq (a virtual machine, or no frequency driver loaded)"
    else:
        value = ", ".join(f"{n}={g}" for n, g in sorted(governors.items()))
    checks.append(_check("cpu governor", bool(governors) and not slow, value, _GOVERNOR_FIX, True))
    isolated = _read(sysfs / "devices" / "system" / "cpu" / "isolated") or ""
    checks.append(
        _check(
            "isolated cpus",
            bool(isolated),
            isolated or "none",
            "boot with isolcpus=2,3 nohz_full=2,3 (one CPU per arm process) and name them "
            "in the lab file ([master] cpu = 2, [slave] cpu = 3)",
            False,
        )
    )
    return checks


def missing(checks: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The required checks that failed."""
    return [c for c in checks if c["required"] and not c["ok"]]


def realtime_ok(checks: list[dict[str, Any]], allow_no_rt: bool = False) -> bool:
    """True when every required check passed, or running without real time is allowed."""
    return allow_no_rt or not missing(checks)


def format_checks(checks: list[dict[str, Any]], allow_no_rt: bool = False) -> list[str]:
    """Report lines for a person, each failed check with its fix."""
    lines = []
    for c in checks:
        mark = "ok" if c["ok"] else ("MISSING" if c["required"] else "advice")
        line = f"  {c['check']}: {mark} ({c['value']})"
        if not c["ok"]:
            line += f"\n      fix: {c['fix']}"
        lines.append(line)
    if allow_no_rt:
        lines.append(f"  {ALLOW_FLAG}: real time NOT enforced (franky-sim or a rehearsal only)")
    return lines


def refusal(checks: list[dict[str, Any]]) -> str:
    """Why real arms may not start on this machine, each missing item with its fix
    (empty when none is missing)."""
    gone = missing(checks)
    if not gone:
        return ""
    lines = [f"real arms need a real-time machine; missing here ({len(gone)}):"]
    for c in gone:
        lines.append(f"  {c['check']}: {c['value']}\n      fix: {c['fix']}")
    lines.append(f"For franky-sim or a rehearsal without a person at the master: {ALLOW_FLAG}")
    return "\n".join(lines)
