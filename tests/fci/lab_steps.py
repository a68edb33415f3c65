"""Steps the fci tests share: franky-sim's lab, the console's confirmations of the
start-up motions."""

from __future__ import annotations

import time

from haptwin.control.ipc import commands as cmd
from haptwin.control.lab_config import ArmSpec, LabConfig
from haptwin.runtime.supervisor import CommandRejected


def franky_lab(master: str, slave: str, **kwargs) -> LabConfig:
    """A lab of two franky-sim FR3s at ``master`` and ``slave``: without real time
    (``allow_no_rt``, as ``--allow-no-rt``: franky-sim is no real-time robot on a shared
    machine), with haptwin's gravity named (franky-sim's model answers zeros, which
    the start-up's gravity check refuses), its layout registered unless ``kwargs`` say
    ``registered=False`` (franky-sim has no table: the tests' layouts are placed around
    its arm); ``kwargs`` as ``LabConfig``'s."""
    return LabConfig(
        ArmSpec("fr3", master, gravity="haptwin"),
        ArmSpec("fr3", slave, gravity="haptwin"),
        allow_no_rt=True,
        **{"registered": True, **kwargs},
    )


def wait_for(predicate, timeout: float, period: float = 0.1) -> bool:
    """True once ``predicate()`` is, polled every ``period`` s; False after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def phases(lab) -> dict[str, str]:
    """Each arm's phase."""
    return {role: arm.get("phase") for role, arm in lab.status()["arms"].items()}


def faults(lab) -> dict[str, list[str]]:
    """Each arm's latched faults."""
    return {role: arm.get("faults", []) for role, arm in lab.status()["arms"].items()}


def awaiting(lab) -> dict[str, str]:
    """The start-up motion each arm waits for ("none" when it waits for nothing)."""
    return {role: arm.get("awaiting", "none") for role, arm in lab.status()["arms"].items()}


def confirm_until(lab, done, timeout: float, confirmed: list | None = None) -> bool:
    """Give the console's word to every motion an arm waits for until ``done()``; the
    motions confirmed are appended to ``confirmed``. False on timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if done():
            return True
        for motion in set(awaiting(lab).values()) - {"none"}:
            try:
                lab.send(cmd.ConfirmMotion(motion))
            except CommandRejected:  # the arm moved on meanwhile
                continue
            if confirmed is not None:
                confirmed.append(motion)
        time.sleep(0.1)
    return done()


def couple(lab, timeout: float) -> bool:
    """Confirm each start-up motion until both arms are coupled."""

    def coupled() -> bool:
        return {a.get("phase") for a in lab.status()["arms"].values()} == {"coupled"}

    return confirm_until(lab, coupled, timeout)
