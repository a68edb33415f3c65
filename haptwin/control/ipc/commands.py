"""Commands from the console to the control process, and the control process's replies.

Each command is a frozen dataclass that checks its own fields on construction; the
control process applies it between ticks and checks it again against its state (an
obstacle on a hole, a hand target while the autopilot drives). Either check failing
gives a ``Reply`` with ``ok=False`` and the reason, and nothing changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from haptwin.control.config import ChannelWeights, Condition, FixtureConfig
from haptwin.control.link.delay import LinkConfig
from haptwin.control.link.passivity import PassivityMode
from haptwin.errors import ConfigError
from haptwin.ranges import Range, require_finite
from haptwin.task.layout_edit import AddObstacle as AddObstacle
from haptwin.task.layout_edit import MoveObstacle as MoveObstacle
from haptwin.task.layout_edit import RemoveObstacle as RemoveObstacle

#: A trial's time limit and its longest armed wait [s] (the API's schemas use it too).
TRIAL_TIME_S = Range(0.0, 3600.0, low_open=True, unit="s")


@dataclass(frozen=True)
class SetCondition:
    condition: str

    def __post_init__(self) -> None:
        Condition.parse(self.condition)


@dataclass(frozen=True)
class SetWeights:
    real: float
    virtual: float

    def __post_init__(self) -> None:
        ChannelWeights(self.real, self.virtual)


@dataclass(frozen=True)
class SetFixture:
    gain: float
    distance: float

    def __post_init__(self) -> None:
        FixtureConfig(self.gain, self.distance)


@dataclass(frozen=True)
class SetHandTarget:
    """Where the interactive hand pulls the master's end effector [m], master base frame."""

    x: float
    y: float
    z: float

    def __post_init__(self) -> None:
        require_finite("hand_target", self.x, self.y, self.z)


@dataclass(frozen=True)
class SetAutopilot:
    on: bool


@dataclass(frozen=True)
class StartTrial:
    """Reset to neutral and arm a trial; the autopilot operates if ``autopilot``.

    The trial runs from the tick the peg leaves the start hole and is aborted when it
    has run ``max_time_s`` without completing, or stayed armed ``max_armed_s`` without
    starting.
    """

    participant_seed: int = 0
    autopilot: bool = True
    max_time_s: float = 180.0
    max_armed_s: float = 60.0
    #: The trial's number, given by the console's study database (the one authority,
    #: so that the database, the recording and the telemetry agree); ``None``: the
    #: control process counts on from its last trial.
    trial_id: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.participant_seed, int) or self.participant_seed < 0:
            raise ConfigError("participant_seed", "must be a non-negative integer")
        for name in ("max_time_s", "max_armed_s"):
            value = getattr(self, name)
            if value not in TRIAL_TIME_S:
                raise ConfigError(name, f"must lie in {TRIAL_TIME_S}, got {value!r}")
        trial_id = self.trial_id
        if trial_id is not None and (
            not isinstance(trial_id, int) or isinstance(trial_id, bool) or not 0 < trial_id < 2**53
        ):
            raise ConfigError("trial_id", f"must be a positive integer, got {trial_id!r}")


@dataclass(frozen=True)
class StopTrial:
    """Abort the armed or running trial; ``reason`` must contain text."""

    reason: str = "stopped by the experimenter"

    def __post_init__(self) -> None:
        if not isinstance(self.reason, str) or not self.reason.strip():
            raise ConfigError("reason", "a stop needs a reason (text, not only spaces)")


@dataclass(frozen=True)
class GetTrial:
    """Ask for the current trial's id, state, start time and end reason; changes nothing."""


@dataclass(frozen=True)
class SetLink:
    """The simulated link between the sides and both sides' passivity mode (issue 17):
    one-way ``delay_ms`` and ``jitter_ms`` [ms] and the loss probability ``loss``, the
    same both ways (``control.link.delay.LinkConfig``), and ``passivity`` (``off``, ``tdpa``,
    ``two-layer``). The sides are rebuilt on the new link and the arms align from where
    they stand, as after a reset, with any latched fault kept. Refused while a trial is
    armed or running."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    passivity: str = "off"

    def __post_init__(self) -> None:
        require_finite("link", self.delay_ms, self.jitter_ms, self.loss)
        self.link_config()
        PassivityMode.parse(self.passivity)

    def link_config(self, seed: int = 0) -> LinkConfig:
        """The link these numbers describe, its draws seeded by ``seed``."""
        return LinkConfig(self.delay_ms / 1000.0, self.jitter_ms / 1000.0, self.loss, seed)


@dataclass(frozen=True)
class LinkOutage:
    """A fault drill: the link between the arms delivers nothing for ``seconds``
    (0 < seconds ≤ 10), as a cable pulled and plugged back in, in the simulation and
    between a lab's arm processes alike (``runtime.link_setting``). The arms' watchdogs
    stop them (``stale_packet``) and the live trial aborts; a reset couples them again.
    It can stop the arms, never move them."""

    seconds: float

    def __post_init__(self) -> None:
        require_finite("seconds", self.seconds)
        if not 0 < self.seconds <= 10:
            raise ConfigError("seconds", f"must be in (0, 10] s, got {self.seconds!r}")


@dataclass(frozen=True)
class Reset:
    """Back to the neutral pose, faults cleared, trial idle."""


@dataclass(frozen=True)
class EStop:
    """Latch a damped safe stop on both arms until ``Reset``."""


@dataclass(frozen=True)
class ConfirmMotion:
    """Real arms: the operator's word for the start-up motion ``phase`` ("approach",
    "descend", "align" or "resume", ``lab_link.Motion``), given with their hands off the master and
    standing by the stop. Only an arm waiting for that motion starts it."""

    phase: str

    def __post_init__(self) -> None:
        from haptwin.control.ipc.lab_link import Motion

        if not isinstance(self.phase, str):
            raise ConfigError("phase", f"must be a motion's name, got {self.phase!r}")
        Motion.parse(self.phase)


@dataclass(frozen=True)
class Shutdown:
    """Bring the arms to a safe stop and end the control process."""


Command = (
    SetCondition
    | SetWeights
    | SetFixture
    | AddObstacle
    | MoveObstacle
    | RemoveObstacle
    | SetHandTarget
    | SetAutopilot
    | StartTrial
    | StopTrial
    | GetTrial
    | SetLink
    | LinkOutage
    | Reset
    | EStop
    | ConfirmMotion
    | Shutdown
)


@dataclass(frozen=True)
class Envelope:
    """A command with the id its reply will carry."""

    id: int
    command: Any


@dataclass(frozen=True)
class Reply:
    """The control process's answer to command ``id``."""

    id: int
    ok: bool
    error: str = ""
    data: dict[str, Any] = field(default_factory=dict)
