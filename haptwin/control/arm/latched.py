"""The refusal of commands that could move an arm while a stop is latched.

Only an explicit reset clears a latched stop (e-stop, overrun, a lost console, a fault
of either arm). Until then, whatever would move an arm or start the task again (a
trial's start, the autopilot, the operator's simulated hand) is refused with
``StopLatched``, which names what latched; the console answers it with a 409.
"""

from __future__ import annotations

from collections.abc import Iterable

from haptwin.control.ipc import commands as cmd
from haptwin.errors import HaptwinError


class StopLatched(HaptwinError):
    """A command refused because a stop is latched; nothing changed.

    Args:
        latched: the latched fault names (``FAULT_BITS`` names), without repeats.
        sides: which arms hold them, for the message ("the master and the slave").
    """

    def __init__(self, latched: Iterable[str], sides: str = "") -> None:
        self.latched = list(dict.fromkeys(str(f) for f in latched))
        where = f" on {sides}" if sides else ""
        super().__init__(f"{', '.join(self.latched)} latched{where} — reset first")


def moves_an_arm(command: object) -> bool:
    """True for the commands a latched stop refuses: a trial's start (it moves both arms
    to the start pose and arms the task), the autopilot switched on, the hand's target.
    Switching the autopilot off, stopping a trial, settings and obstacles stay allowed."""
    match command:
        case cmd.StartTrial() | cmd.SetHandTarget():
            return True
        case cmd.SetAutopilot(on=on):
            return bool(on)
    return False


def latched_faults(master: Iterable[str], slave: Iterable[str]) -> tuple[list[str], str]:
    """The faults latched on either arm (master's first) and the arms that hold them."""
    master, slave = [str(f) for f in master], [str(f) for f in slave]
    sides = [name for name, faults in (("the master", master), ("the slave", slave)) if faults]
    return list(dict.fromkeys(master + slave)), " and ".join(sides)


def refuse_while_latched(master: Iterable[str], slave: Iterable[str]) -> None:
    """Raise ``StopLatched`` if either arm has a stop latched."""
    latched, sides = latched_faults(master, slave)
    if latched:
        raise StopLatched(latched, sides)
