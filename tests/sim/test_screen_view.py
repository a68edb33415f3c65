"""The participant screen as the simulated person sees it (``sim.screen_view``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from haptwin.errors import ConfigError
from haptwin.sim.headless_trial import TrialSpec
from haptwin.sim.screen_view import SCREEN_LATENCY_S, ScreenView
from haptwin.task.plan import TaskView


def _view(i: int) -> TaskView:
    return TaskView(np.full(3, float(i)), np.zeros(3), np.zeros(3))


def test_the_screen_shows_a_frame_every_period_after_its_latency():
    # 1 ms ticks, 100 Hz frames (every 10 ticks), each shown 3 ticks after it was taken
    screen = ScreenView(0.001, fps=100.0, latency_s=0.003)
    shown = [float(screen.see(_view(t)).peg_tip[0]) for t in range(25)]
    # the first view until the first frame appears at tick 3; frame 10 from 13; 20 from 23
    assert shown == [0.0] * 13 + [10.0] * 10 + [20.0] * 2


def test_the_default_screen_is_the_camera_s_frame_rate_and_the_measured_latency():
    screen = ScreenView(0.001)
    assert screen.period == 67  # 15 Hz
    assert screen.latency == round(SCREEN_LATENCY_S * 1000) == 15


def test_a_visibility_other_than_direct_or_screen_is_refused():
    with pytest.raises(ConfigError, match="visibility"):
        TrialSpec(visibility="telepathy")
    assert dataclasses.replace(TrialSpec(), visibility="screen").visibility == "screen"


@pytest.mark.parametrize("visibility", ["direct", "screen"])
def test_the_simulated_operator_plans_from_the_screen_s_frames_only_when_it_watches_it(
    visibility, monkeypatch
):
    """Under ``screen`` the operator's hands get the slave's task as the screen shows
    it: a new picture every 67 ticks (15 Hz); looking directly, one every tick."""
    from haptwin.sim.session import SimSession

    session = SimSession(autopilot=True, visibility=visibility)
    seen: list[float] = []
    step = session.hands.step

    def watched(state, view, coupled):
        seen.append(float(view.peg_tip[0]))
        return step(state, view, coupled)

    monkeypatch.setattr(session.hands, "step", watched)
    for _ in range(400):
        session.tick()
    changes = np.flatnonzero(np.diff(seen))
    if visibility == "screen":
        assert len(changes) > 0 and np.all(np.diff(changes) % 67 == 0), changes
    else:
        assert len(changes) > 300  # the peg tip's tremor, seen as it happens
