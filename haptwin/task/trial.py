"""One trial of the paper's task, judged on the slave's measured peg tip (§V).

A trial goes idle → armed → running → completed | aborted. It is armed at the current
pose, runs from the tick the peg tip rises above the start hole's rim, and completes at
the bottom of the finish hole. It is aborted by an explicit stop (with its reason), an
e-stop, a fault on either arm, staying armed too long, or running past its time limit.

The same machine runs in simulation and on real arms: each tick it takes the time, the
slave's peg tip from forward kinematics of the slave's *measured* joint angles (never the
simulator's truth), the fault names of both arms and, where one is measured, the puck.
It also says whether the peg tip is in a fine-manipulation region (the paper's Fig. 6:
a peg-in-hole operation, ``TaskGeometry.is_fine``; the slide, between the peg at the
puck's bottom and the puck at its goal, is gross) and notes the first time each of the
task's sub-goals is met (``MILESTONES``).

Nothing here knows how the arms are driven: the task's geometry and plain numbers only.
Per tick it allocates nothing unless a milestone is still open or the trial ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from haptwin.errors import ConfigError, StateConflict
from haptwin.task.layout import TaskLayout
from haptwin.task.plan import BOTTOM_TOLERANCE, TaskGeometry, TaskView, horizontal_distance
from haptwin.task.trial_state import TrialState

#: The task's sub-goals in order, as ``Trial.milestones`` names them.
MILESTONES = ("left_start_hole", "peg_at_puck_bottom", "puck_at_goal", "peg_at_finish_bottom")
#: Longest time limit [s] a trial takes, armed or running (as ``StartTrial`` checks).
MAX_LIMIT_S = 3600.0

_LIVE = (TrialState.ARMED, TrialState.RUNNING)


class TrialRefused(StateConflict):
    """A trial command the trial's state does not allow; nothing was changed."""


def _check_limit(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and 0.0 < value <= MAX_LIMIT_S):
        raise ConfigError(name, f"must lie in (0, {MAX_LIMIT_S:g}] s, got {value!r}")
    return value


class Trial:
    """The trial state machine; one per runtime, its id counting up across trials.

    Args:
        geometry: the task's fixed points (slave base frame [m]); replace it with
            ``set_geometry`` when the layout changes.

    Attributes:
        id: the current (or last) trial's id, 0 before the first.
        state: ``TrialState``.
        reason: ``"completed"``, why it was aborted, or ``""`` while idle or live.
        armed_at, started_at, ended_at: times [s] on the caller's clock, or None.
        max_time_s, max_armed_s: the limits [s] of the current trial.
        milestones: first time [s] each of ``MILESTONES`` was met while the trial was
            live, None until then.
        fine: True when the last peg tip given to ``step`` was in a fine region.
    """

    def __init__(self, geometry: TaskGeometry) -> None:
        self.geometry = geometry
        self.id = 0
        self.state = TrialState.IDLE
        self.reason = ""
        self.armed_at: float | None = None
        self.started_at: float | None = None
        self.ended_at: float | None = None
        self.max_time_s = 180.0
        self.max_armed_s = 60.0
        self.milestones: dict[str, float | None] = dict.fromkeys(MILESTONES)
        self.fine = False
        self._met = 0  # how many milestones are met
        self._puck = np.zeros(3)  # the puck's base centre, measured or estimated [m]
        self._start_top = 0.0
        self.set_geometry(geometry)

    # -- state ---------------------------------------------------------------------------

    @property
    def live(self) -> bool:
        """Armed or running: the trial has not ended."""
        return self.state in _LIVE

    @classmethod
    def for_layout(cls, layout: TaskLayout) -> Trial:
        """A machine judging against ``layout``'s geometry."""
        return cls(TaskGeometry(layout))

    def set_layout(self, layout: TaskLayout) -> None:
        """``set_geometry`` of ``layout``'s geometry."""
        self.set_geometry(TaskGeometry(layout))

    def set_geometry(self, geometry: TaskGeometry) -> None:
        """Judge from now on against ``geometry`` (an obstacle edit, a new layout)."""
        self.geometry = geometry
        layout = geometry.layout
        start = layout.start_hole
        self._start_top = float(layout.at(start.xy, start.height)[2])

    def clock(self, t: float) -> float:
        """Time [s] on the trial's clock at ``t``: from the peg leaving the start hole, to
        now while running, to its end once ended; 0 before it runs."""
        if self.started_at is None:
            return 0.0
        end = self.ended_at if self.ended_at is not None else t
        return max(float(end) - self.started_at, 0.0)

    def status(self, latched: Sequence[str] = ()) -> dict:
        """The current (or last) trial: id, state, start and end time [s], reason, its
        time limit [s], and ``latched``, the stops held on either arm (a new trial waits
        for a reset)."""
        return {
            "trial_id": self.id,
            "state": self.state.label,
            "started_at": self.started_at,
            "ended_at": self.ended_at,
            "reason": self.reason,
            "max_time_s": self.max_time_s,
            "latched": list(latched),
        }

    # -- commands ------------------------------------------------------------------------

    def refuse_while_live(self) -> None:
        """``TrialRefused`` while a trial is armed or running: a new one waits for its end."""
        if self.live:
            raise TrialRefused(f"trial {self.id} is {self.state.label}; stop it first")

    def arm(
        self,
        t: float,
        max_time_s: float = 180.0,
        max_armed_s: float = 60.0,
        trial_id: int | None = None,
    ) -> int:
        """Arm a new trial at time ``t`` [s] at the current pose; returns its id:
        ``trial_id`` (the console's number, one from the study database to the page)
        or, without one, the last id plus one.

        ``TrialRefused`` while a trial is armed or running or when ``trial_id`` is the
        last trial's (its rows would read as that one's), ``ConfigError`` for a limit
        outside (0, 3600] s; either way nothing changes.
        """
        self.refuse_while_live()
        if trial_id is not None and trial_id == self.id:
            raise TrialRefused(f"trial {self.id} has run already")
        max_time_s = _check_limit("max_time_s", max_time_s)
        max_armed_s = _check_limit("max_armed_s", max_armed_s)
        self.id = self.id + 1 if trial_id is None else int(trial_id)
        self.state = TrialState.ARMED
        self.reason = ""
        self.armed_at = float(t)
        self.started_at = self.ended_at = None
        self.max_time_s, self.max_armed_s = max_time_s, max_armed_s
        self.milestones = dict.fromkeys(MILESTONES)
        self._met = 0
        layout = self.geometry.layout
        self._puck[:] = layout.at(layout.puck.start_xy, 0.0)
        return self.id

    def stop(self, t: float, reason: str) -> None:
        """The experimenter's stop: abort the live trial with ``reason``;
        ``TrialRefused`` (and no change) when none is live."""
        if not self.live:
            raise TrialRefused("no trial is running")
        self.abort(t, reason)

    def abort(self, t: float, reason: str) -> bool:
        """Abort the live trial with ``reason`` (e-stop, reset, a failed operator);
        returns whether one was live. An ended trial keeps its end."""
        if not self.live:
            return False
        self.state = TrialState.ABORTED
        self.reason = reason
        self.ended_at = float(t)
        return True

    def clear(self) -> None:
        """Make an ended trial idle (a reset after its end); its id stays counted.
        ``TrialRefused`` while one is live: end it first (``abort``)."""
        if self.live:
            raise TrialRefused(f"trial {self.id} is {self.state.label}; end it first")
        self.state = TrialState.IDLE
        self.reason = ""
        self.armed_at = self.started_at = self.ended_at = None

    # -- per tick ------------------------------------------------------------------------

    def step(
        self,
        t: float,
        peg_tip: np.ndarray,
        master_faults: Sequence[str] = (),
        slave_faults: Sequence[str] = (),
        puck: np.ndarray | None = None,
        puck_bottom: np.ndarray | None = None,
    ) -> TrialState:
        """Advance by one tick; returns the state after it.

        Args:
            t: time [s], on the clock ``arm`` was given.
            peg_tip: the slave's peg tip from its measured joint angles, slave base
                frame [m], (3,).
            master_faults, slave_faults: names of the faults latched and the errors
                reported on each arm; any of them aborts a live trial.
            puck: the puck's base centre [m], (3,), where it is measured (the
                simulation). Without it the puck is taken to stay at its start until
                the peg reaches the bottom of its hole, then to go where the peg tip
                goes while the peg stays below the puck's top.
            puck_bottom: the bottom of the puck's hole [m], (3,); from ``puck`` and the
                layout when omitted.
        """
        m = self.milestones
        live = self.state in _LIVE
        sliding = live and m["peg_at_puck_bottom"] is not None and m["puck_at_goal"] is None
        here = puck if puck is not None else (self._puck if live else None)
        self.fine = self.geometry.is_fine(peg_tip, here, sliding)
        state = self.state
        if state not in _LIVE:
            return state
        if master_faults or slave_faults:
            self.abort(t, "fault: " + ", ".join(fault_names(master_faults, slave_faults)))
            return self.state
        if self._met < len(MILESTONES):
            self._note_milestones(t, peg_tip, puck, puck_bottom)
        if state is TrialState.ARMED:
            if peg_tip[2] > self._start_top:
                self.state, self.started_at = TrialState.RUNNING, float(t)
            elif t - self.armed_at > self.max_armed_s:
                self.abort(t, f"armed for {self.max_armed_s:g} s without starting")
        elif self._at_finish_bottom(peg_tip):
            self.state = TrialState.COMPLETED
            self.reason = "completed"
            self.ended_at = float(t)
        elif t - self.started_at > self.max_time_s:
            self.abort(t, f"time limit of {self.max_time_s:g} s")
        return self.state

    def _at_finish_bottom(self, peg_tip: np.ndarray) -> bool:
        g = self.geometry
        bottom = g.finish_bottom
        inside = horizontal_distance(peg_tip, bottom[:2]) < g.hole_half_width
        return bool(inside and peg_tip[2] - bottom[2] < BOTTOM_TOLERANCE)

    def _note_milestones(
        self,
        t: float,
        peg_tip: np.ndarray,
        puck: np.ndarray | None,
        puck_bottom: np.ndarray | None,
    ) -> None:
        """Note the first time of each sub-goal not met yet (they come in order)."""
        g, m = self.geometry, self.milestones
        layout_puck = g.layout.puck
        if puck is None:  # estimated: carried by the peg once it has reached the bottom
            puck = self._puck
            if m["peg_at_puck_bottom"] is not None and peg_tip[2] < puck[2] + layout_puck.height:
                puck[:2] = peg_tip[:2]
        if puck_bottom is None:
            puck_bottom = puck + np.array([0.0, 0.0, layout_puck.bottom_z])
        view = TaskView(peg_tip=peg_tip, puck=puck, puck_bottom=puck_bottom)
        if m["left_start_hole"] is None and peg_tip[2] > self._start_top:
            m["left_start_hole"] = t
        if (
            m["peg_at_puck_bottom"] is None
            and g.peg_in_puck(view)
            and peg_tip[2] - puck_bottom[2] < BOTTOM_TOLERANCE
        ):
            m["peg_at_puck_bottom"] = t
        if m["puck_at_goal"] is None and g.puck_at_goal(view):
            m["puck_at_goal"] = t
        if m["peg_at_finish_bottom"] is None and self._at_finish_bottom(peg_tip):
            m["peg_at_finish_bottom"] = t
        self._met = sum(v is not None for v in m.values())


def fault_names(master: Sequence[str], slave: Sequence[str]) -> list[str]:
    """The faults of both arms as "master estop", …; an arm's ``peer_fault`` is left out
    while the other arm holds a fault of its own (that fault is the cause)."""
    peer = "peer_fault"
    own_m, own_s = [f for f in master if f != peer], [f for f in slave if f != peer]
    names = [f"master {f}" for f in master if f != peer or not own_s]
    return names + [f"slave {f}" for f in slave if f != peer or not own_m]
