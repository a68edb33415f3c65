"""What a simulated person sees of the slave's task: directly, or on the participant screen.

A study sets ``visibility`` per condition (the paper's next experiment: an operator who
cannot see the slave's workspace):

- ``"direct"``: the person looks at the slave's side. The simulated operator takes the
  slave's task as it reaches the master's side (``SimSession._seen``: the slave's record
  as the link delivers it), as it always has; with no link delay that is the live task.
- ``"screen"``: the person watches the participant screen (``server.camera_render``).
  The camera samples what reaches the master's side at its frame rate
  (``CAMERA_FPS``, 15 Hz), and each frame appears ``SCREEN_LATENCY_S`` later: the
  renderer's time per frame, 12-18 ms on the developers' machine (``render_ms`` of
  ``GET /api/participant`` under the built-in simulation, 2026-12-25), taken as 15 ms.
  A browser's and a monitor's own latency are not modelled: the figure is a lower
  bound of a real screen's.

Nothing here depends on the condition; a study chooses the visibility of each.
"""

from __future__ import annotations

from collections import deque

from haptwin.errors import ConfigError
from haptwin.task.plan import TaskView

VISIBILITIES = ("direct", "screen")
#: The participant screen's camera's frame rate [Hz] (``server.camera_render.CameraSpec``).
CAMERA_FPS = 15.0
#: The participant screen's latency from a frame's pose to its display [s] (above).
SCREEN_LATENCY_S = 0.015


def check_visibility(value: object) -> str:
    """``value`` if it is a visibility, else ``ConfigError``."""
    if value not in VISIBILITIES:
        raise ConfigError("visibility", f"must be one of {list(VISIBILITIES)}, got {value!r}")
    return str(value)


class ScreenView:
    """The participant screen between the view that reaches the master's side and the
    person: a frame every ``1 / fps`` s, shown ``latency_s`` after it was taken.

    Args:
        dt: the tick [s] at which ``see`` is called.
        fps: the camera's frame rate [Hz].
        latency_s: from a frame's pose to its display [s].
    """

    def __init__(
        self, dt: float, fps: float = CAMERA_FPS, latency_s: float = SCREEN_LATENCY_S
    ) -> None:
        if not (dt > 0 and fps > 0 and latency_s >= 0):
            raise ConfigError("screen", f"needs dt, fps > 0 and latency >= 0, got {dt, fps}")
        self.period = max(round(1.0 / (fps * dt)), 1)
        self.latency = round(latency_s / dt)
        self._tick = -1
        self._frames: deque[tuple[int, TaskView]] = deque()
        self._shown: TaskView | None = None

    def see(self, view: TaskView) -> TaskView:
        """What the screen shows this tick, given the ``view`` that reaches the master's
        side now (the first view until the first frame appears)."""
        self._tick += 1
        if self._tick % self.period == 0:
            self._frames.append((self._tick + self.latency, view))
        while self._frames and self._frames[0][0] <= self._tick:
            self._shown = self._frames.popleft()[1]
        if self._shown is None:
            self._shown = view
        return self._shown
