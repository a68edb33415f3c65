"""How every loop refuses a console command: one reply for one refusal, the same from
the simulation's control process and from each arm process."""

from __future__ import annotations

from haptwin.control.arm.latched import StopLatched
from haptwin.control.ipc.commands import Reply
from haptwin.errors import HaptwinError, StateConflict


class CommandRefused(HaptwinError):
    """A command the loop does not take (unknown, or what this kind of arm lacks: the
    simulated operator on real arms); nothing was changed. Both command appliers (the
    simulation's ``SimSession.apply`` and the lab master's ``LabCommands.apply``) refuse
    with it."""


class StateRefused(CommandRefused, StateConflict):
    """A command the arms' state does not allow now (not yet coupled, no motion awaiting
    that word, a trial already run); nothing was changed (the console's 409)."""


def refusal(command_id: int, exc: HaptwinError) -> Reply:
    """The reply refusing command ``command_id`` for ``exc``: its words, with what latched
    for a ``StopLatched`` and ``conflict`` for a ``StateConflict`` (the console's 409)."""
    if isinstance(exc, StopLatched):
        return Reply(command_id, False, str(exc), {"latched": exc.latched})
    if isinstance(exc, StateConflict):
        return Reply(command_id, False, str(exc), {"conflict": True})
    return Reply(command_id, False, error=str(exc))
