"""A CPU of its own for the live loop: the dedicated-core pacing mode's set-up.

In this mode the loop runs at ``SCHED_FIFO``, pinned to one CPU, and spins to each
deadline without ever sleeping (``runtime.pacing``). Sleeping is what costs the late
ticks on a virtual machine: the timer that wakes an idle CPU can fire 1-2 ms late,
while a busy loop that never leaves the CPU sees no such gaps (PLATFORM-NOTES).

A ``SCHED_FIFO`` task that never sleeps meets the kernel's real-time throttle: it may
use only ``kernel.sched_rt_runtime_us`` of every ``sched_rt_period_us`` (950 ms of
each second by default), and is then taken off its CPU for the rest, a 50 ms gap
every second. The mode therefore needs one of:

- the throttle lifted: ``-1`` written to ``/proc/sys/kernel/sched_rt_runtime_us``
  (root), and the old value written back when the loop ends;
- an isolated CPU (``isolcpus=`` on the kernel command line, listed in
  ``/sys/devices/system/cpu/isolated``): no other task is scheduled there, so the
  loop competes with nothing (with the throttle left in force the kernel may still
  idle that CPU for the throttled part of each period; lifting it as well, where
  permitted, removes that too).

``DedicatedCore.acquire`` takes an isolated CPU if there is one and lifts the
throttle if it can; it says which of the two it got and refuses, with what to do,
when it gets neither. ``options`` reports what a machine allows without changing it
(``haptwin doctor``). Paths are arguments so that tests use fake files.

Lifting the throttle is machine-wide while the loop runs: a runaway real-time task
elsewhere could then take a CPU for good. A loop that is killed (SIGKILL) cannot
write the old value back; ``options`` then shows the throttle off.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from haptwin.errors import HaptwinError
from haptwin.runtime.realtime import fifo_priority

RT_RUNTIME = Path("/proc/sys/kernel/sched_rt_runtime_us")
ISOLATED = Path("/sys/devices/system/cpu/isolated")
ONLINE = Path("/sys/devices/system/cpu/online")
#: ``sched_rt_runtime_us`` value that switches the throttle off.
UNTHROTTLED = -1
#: Priority of the loop in this mode (libfranka's own loop uses 99 on a real arm).
FIFO_PRIORITY = 80

_HOW_TO = (
    "run as root (haptwin then writes -1 to /proc/sys/kernel/sched_rt_runtime_us while "
    "the loop runs and restores it after), or boot with isolcpus=N nohz_full=N to give "
    "the loop CPU N; or use the default shared pacing"
)


class DedicatedCoreRefused(HaptwinError):
    """The machine allows neither a lifted real-time throttle nor an isolated CPU."""


def cpu_list(text: str) -> list[int]:
    """CPUs of a kernel CPU list such as ``"1,3-5"`` (empty text: none)."""
    cpus: list[int] = []
    for part in text.strip().split(","):
        if not part:
            continue
        low, _, high = part.partition("-")
        cpus.extend(range(int(low), int(high or low) + 1))
    return cpus


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


@dataclass(frozen=True)
class CoreOptions:
    """What a machine allows the dedicated-core mode.

    Attributes:
        online: CPUs that are online.
        isolated: isolated CPUs (none without ``isolcpus``).
        rt_runtime_us: the throttle's runtime (``-1``: off), ``None`` if unreadable.
        can_lift: this process may write the throttle (root, file writable).
    """

    online: tuple[int, ...]
    isolated: tuple[int, ...]
    rt_runtime_us: int | None
    can_lift: bool

    @property
    def throttle_off(self) -> bool:
        return self.rt_runtime_us == UNTHROTTLED

    @property
    def usable(self) -> bool:
        """True when the mode can start here."""
        return bool(self.isolated) or self.throttle_off or self.can_lift

    def refusal(self) -> str:
        """Why the mode cannot start and what to do ("" when it can)."""
        if self.usable:
            return ""
        return (
            "dedicated-core pacing needs the real-time throttle lifted or an isolated CPU, "
            f"and this machine allows neither (sched_rt_runtime_us={self.rt_runtime_us}, "
            f"not writable by this user; no isolated CPUs): {_HOW_TO}"
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "usable": self.usable,
            "online_cpus": list(self.online),
            "isolated_cpus": list(self.isolated),
            "sched_rt_runtime_us": self.rt_runtime_us,
            "can_lift_throttle": self.can_lift,
            "refusal": self.refusal(),
        }


def options(
    rt_runtime: Path = RT_RUNTIME,
    isolated: Path = ISOLATED,
    online: Path = ONLINE,
    euid: int | None = None,
) -> CoreOptions:
    """What this machine allows, read without changing anything."""
    runtime = _read(rt_runtime)
    try:
        runtime_us = int(runtime) if runtime is not None else None
    except ValueError:
        runtime_us = None
    root = (os.geteuid() if euid is None else euid) == 0
    can_lift = runtime_us is not None and root and os.access(rt_runtime, os.W_OK)
    online_text = _read(online)
    online_cpus = cpu_list(online_text) if online_text else list(range(os.cpu_count() or 1))
    return CoreOptions(
        online=tuple(online_cpus),
        isolated=tuple(cpu_list(_read(isolated) or "")),
        rt_runtime_us=runtime_us,
        can_lift=can_lift,
    )


class DedicatedCore:
    """Holds one CPU for this process's loop until ``release``.

    Args:
        cpu: the CPU to pin to; ``None`` takes the first isolated CPU, else the last
            online one (CPU 0 usually serves more interrupts).
        rt_runtime, isolated, online, euid: the machine's files and user (tests pass
            fakes).
        set_affinity: ``os.sched_setaffinity``; set_fifo: ``fifo_priority``.
    """

    def __init__(
        self,
        cpu: int | None = None,
        rt_runtime: Path = RT_RUNTIME,
        isolated: Path = ISOLATED,
        online: Path = ONLINE,
        euid: int | None = None,
        set_affinity: Callable[[int, set[int]], None] = os.sched_setaffinity,
        set_fifo: Callable[[int], bool] = fifo_priority,
    ) -> None:
        self.cpu = cpu
        self._paths = (rt_runtime, isolated, online)
        self._euid = euid
        self._set_affinity = set_affinity
        self._set_fifo = set_fifo
        self._restore: int | None = None
        self.grant: dict[str, Any] | None = None

    def acquire(self) -> dict[str, Any]:
        """Pin, lift the throttle where permitted, raise to ``SCHED_FIFO``; returns what
        it got: ``cpu``, ``isolated`` (the CPU is an isolated one) and ``rt_throttle``
        (``"lifted"``, ``"already off"`` or ``"in force"``). Raises
        ``DedicatedCoreRefused`` with what to do, before pinning or writing anything,
        when neither way is open, the CPU is not online, or ``SCHED_FIFO`` is refused."""
        rt_runtime, isolated, online = self._paths
        found = options(rt_runtime, isolated, online, self._euid)
        if not found.usable:
            raise DedicatedCoreRefused(found.refusal())
        cpu = self.cpu
        if cpu is None:
            cpu = found.isolated[0] if found.isolated else found.online[-1]
        if cpu not in found.online:
            raise DedicatedCoreRefused(
                f"CPU {cpu} is not online (online: {', '.join(map(str, found.online))})"
            )
        on_isolated = cpu in found.isolated
        if not on_isolated and not found.throttle_off and not found.can_lift:
            raise DedicatedCoreRefused(
                f"CPU {cpu} is not isolated (isolated: {list(found.isolated) or 'none'}) and "
                f"the real-time throttle cannot be lifted by this user: {_HOW_TO}"
            )
        if not self._set_fifo(FIFO_PRIORITY):
            raise DedicatedCoreRefused(
                "dedicated-core pacing needs SCHED_FIFO, which this user may not set: "
                "run as root or raise the rtprio limit (haptwin doctor --config says how)"
            )
        self._set_affinity(0, {cpu})
        throttle = "already off" if found.throttle_off else "in force"
        if not found.throttle_off and found.can_lift:
            rt_runtime.write_text(f"{UNTHROTTLED}\n")
            self._restore = found.rt_runtime_us
            throttle = "lifted"
        self.grant = {"cpu": cpu, "isolated": on_isolated, "rt_throttle": throttle}
        return self.grant

    def release(self) -> None:
        """Write the throttle's old value back (if this object lifted it); idempotent."""
        if self._restore is not None:
            self._paths[0].write_text(f"{self._restore}\n")
            self._restore = None
