"""A study trial's lifecycle: pending → armed → running → completed | aborted.

``armed``: reset to the neutral pose, waiting for the peg to leave the start hole;
``running``: the clock runs; ``completed``: the peg reached the finish hole's bottom;
``aborted``: stopped, e-stop, a fault, a timeout, or a recording failure, with the
reason kept. A pending trial may also be aborted (skipped by the experimenter). No
other move is allowed, so a trial is never silently dropped or reopened.

A trial's end is recorded when the control process ends it; its files have a state of
their own (``FilesStatus``): ``pending`` while its stream is being finalised to
Parquet, then ``ready``, or ``failed`` (the stream stays, and is finalised again when
the disk has room or at the next start). Finalising never changes the trial's status.
"""

from __future__ import annotations

import enum

from haptwin.errors import StateConflict


class TrialStatus(enum.StrEnum):
    PENDING = "pending"
    ARMED = "armed"
    RUNNING = "running"
    COMPLETED = "completed"
    ABORTED = "aborted"


ALLOWED: dict[TrialStatus, frozenset[TrialStatus]] = {
    TrialStatus.PENDING: frozenset({TrialStatus.ARMED, TrialStatus.ABORTED}),
    TrialStatus.ARMED: frozenset({TrialStatus.RUNNING, TrialStatus.ABORTED}),
    TrialStatus.RUNNING: frozenset({TrialStatus.COMPLETED, TrialStatus.ABORTED}),
    TrialStatus.COMPLETED: frozenset(),
    TrialStatus.ABORTED: frozenset(),
}
TERMINAL = frozenset({TrialStatus.COMPLETED, TrialStatus.ABORTED})


class FilesStatus(enum.StrEnum):
    """The state of an ended trial's files ("" before its end: nothing recorded yet)."""

    PENDING = "pending"
    READY = "ready"
    FAILED = "failed"


def files_status_after(old: str, new: str) -> str:
    """The files' state once ``new`` is reported over ``old``: a finalised state
    (ready, failed) is not taken back to pending by a late report of the end, and
    failed becomes ready when finalising is tried again and works."""
    if new == FilesStatus.PENDING and old in (FilesStatus.READY, FilesStatus.FAILED):
        return old
    return FilesStatus(new).value


class LifecycleError(StateConflict):
    """A status change the lifecycle does not allow (the API's 409)."""


def check_transition(old: str, new: str, reason: str = "") -> TrialStatus:
    """The new status if ``old → new`` is allowed; ``LifecycleError`` otherwise. An abort
    needs a reason."""
    try:
        before, after = TrialStatus(old), TrialStatus(new)
    except ValueError as exc:
        raise LifecycleError(f"unknown trial status: {exc}") from None
    if after not in ALLOWED[before]:
        raise LifecycleError(f"a trial cannot go from {before} to {after}")
    if after is TrialStatus.ABORTED and not reason.strip():
        raise LifecycleError("an aborted trial needs a reason")
    return after
