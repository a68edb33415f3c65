"""How every loop refuses a console command: one reply for one refusal, the same from
the simulation's control process and from each arm process."""

from __future__ import annotations

from haptwin.control.ipc.commands import Reply
from haptwin.control.latched import StopLatched
from haptwin.errors import HaptwinError, StateConflict


def refusal(command_id: int, exc: HaptwinError) -> Reply:
    """The reply refusing command ``command_id`` for ``exc``: its words, with what latched
    for a ``StopLatched`` and ``conflict`` for a ``StateConflict`` (the console's 409)."""
    if isinstance(exc, StopLatched):
        return Reply(command_id, False, str(exc), {"latched": exc.latched})
    if isinstance(exc, StateConflict):
        return Reply(command_id, False, str(exc), {"conflict": True})
    return Reply(command_id, False, error=str(exc))
