"""Request and response models of the console's REST API (OpenAPI at ``/docs``)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import Path, Query
from pydantic import BaseModel, ConfigDict, Field

from haptwin.control.config import FIXTURE_DISTANCE_M, FIXTURE_GAIN_N, WEIGHT, Condition
from haptwin.control.ipc.commands import TRIAL_TIME_S
from haptwin.control.ipc.lab_link import Motion
from haptwin.control.link.delay import LINK_DELAY_MS, LINK_JITTER_MS, LINK_LOSS
from haptwin.control.link.passivity import PassivityMode
from haptwin.task.layout import OBSTACLE_COORDINATE_M, OBSTACLE_HEIGHT_M, OBSTACLE_RADIUS_M
from haptwin.task.registration import POINTS

# The bounds below are the ranges the configuration types check (``ranges``): a
# value the config file refuses, the API refuses with the same range.

Finite = dict(allow_inf_nan=False)


class Strict(BaseModel):
    """A request body: no unknown field, no NaN or inf, and every value of its own JSON
    type (pydantic's strict mode): ``false`` is not the number 0, ``"0.6"`` is not a
    number and ``0`` is not ``false``. An integer stands for a float (``1`` is 1.0)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


#: SQLite's largest integer (int64): an id above it names no row of the study database.
ID_MAX = 2**63 - 1
#: A start-up motion's name in a path (``lab_link.Motion``, its waiting word ``none`` not).
MotionName = Literal[tuple(m.label for m in Motion if m is not Motion.NONE)]  # type: ignore[valid-type]

#: A row id in a path (a study, participant or trial): 1 … 2⁶³ − 1, else a 422.
RowId = Annotated[int, Path(ge=1, le=ID_MAX, description="an id, 1 … 2⁶³ − 1")]
#: The same, as an optional query parameter.
RowQuery = Annotated[int | None, Query(ge=1, le=ID_MAX, description="an id, 1 … 2⁶³ − 1")]


#: The passivity modes (``PassivityMode``), as the API's enum.
PassivityName = Literal[tuple(m.value for m in PassivityMode)]  # type: ignore[valid-type]

#: The condition names (``Condition``), as the API's enum.
ConditionName = Literal[tuple(c.value for c in Condition)]  # type: ignore[valid-type]


class ConditionIn(Strict):
    condition: ConditionName


class LinkIn(Strict):
    """The simulated link between the sides and the passivity mode (``cmd.SetLink``)."""

    delay_ms: float = Field(
        0.0, **LINK_DELAY_MS.pydantic(), description=f"one-way delay, {LINK_DELAY_MS}"
    )
    jitter_ms: float = Field(
        0.0, **LINK_JITTER_MS.pydantic(), description=f"its standard deviation, {LINK_JITTER_MS}"
    )
    loss: float = Field(
        0.0, **LINK_LOSS.pydantic(), description=f"probability a packet is lost, {LINK_LOSS}"
    )
    passivity: PassivityName = "off"


class OutageIn(Strict):
    """The link outage drill (``cmd.LinkOutage``)."""

    seconds: float = Field(gt=0.0, le=10.0, description="how long nothing is delivered, (0, 10] s")


class WeightsIn(Strict):
    real: float = Field(**WEIGHT.pydantic(), description=f"real channel weight in {WEIGHT}")
    virtual: float = Field(**WEIGHT.pydantic(), description=f"virtual channel weight in {WEIGHT}")


class FixtureIn(Strict):
    gain: float = Field(**FIXTURE_GAIN_N.pydantic(), description=f"k of eq. 1, {FIXTURE_GAIN_N}")
    distance: float = Field(
        **FIXTURE_DISTANCE_M.pydantic(), description=f"d of eq. 1, {FIXTURE_DISTANCE_M}"
    )


_X = Field(**OBSTACLE_COORDINATE_M.pydantic(), description="axis x [m], slave base frame")
_Y = Field(**OBSTACLE_COORDINATE_M.pydantic(), description="axis y [m], slave base frame")


class ObstacleIn(Strict):
    name: str = Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_]+$")
    x: float = _X
    y: float = _Y
    radius: float = Field(0.02, **OBSTACLE_RADIUS_M.pydantic())
    height: float = Field(0.06, **OBSTACLE_HEIGHT_M.pydantic())


class RegisterIn(Strict):
    point: Literal[POINTS]  # type: ignore[valid-type]


class ObstacleMove(Strict):
    x: float = _X
    y: float = _Y
    radius: float | None = Field(None, **OBSTACLE_RADIUS_M.pydantic())
    height: float | None = Field(None, **OBSTACLE_HEIGHT_M.pydantic())


class ObstacleOut(BaseModel):
    name: str
    x: float
    y: float
    radius: float
    height: float


class AutopilotIn(Strict):
    on: bool


class HandTargetIn(Strict):
    x: float
    y: float
    z: float


#: A free-text reason: 1 … 200 characters, at least one of them not a space. Spelt as a
#: class, not ``\S``: Python's and JSON Schema's (ECMA-262's) whitespace differ (U+001C–
#: U+001F and U+0085 are whitespace to Python only, U+FEFF to ECMA only), so a client
#: validating by the schema would send a reason of only those that the server refuses.
REASON_PATTERN = r"[^\s\x1c-\x1f\x85\ufeff]"


class TrialIn(Strict):
    participant_seed: int = Field(0, ge=0, le=ID_MAX)
    autopilot: bool = True
    max_armed_s: float = Field(
        60.0, **TRIAL_TIME_S.pydantic(), description="longest wait [s] for the trial to start"
    )


class StopIn(Strict):
    reason: str = Field("stopped by the experimenter", max_length=200, pattern=REASON_PATTERN)


class Ack(BaseModel):
    ok: bool = True
    data: dict = {}


# -- studies ---------------------------------------------------------------------------


class StudyIn(Strict):
    name: str = Field(min_length=1, max_length=80)
    seed: int = Field(
        0, ge=0, le=ID_MAX, description="seeds the assignment of participants to orders"
    )
    trials_per_condition: int = Field(3, ge=1, le=20)
    notes: str = Field("", max_length=2000)


class ParticipantIn(Strict):
    code: str = Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_.-]+$")
    age: int | None = Field(None, ge=1, le=129)
    gender: str | None = Field(None, max_length=40)
    handedness: Literal["left", "right", "ambidextrous"] | None = None


class NextTrialIn(Strict):
    autopilot: bool = Field(False, description="the simulated operator drives the master")
    max_time_s: float = Field(180.0, **TRIAL_TIME_S.pydantic(), description="time limit [s]")
    max_armed_s: float = Field(
        60.0, **TRIAL_TIME_S.pydantic(), description="longest wait [s] for the trial to start"
    )
    position: int | None = Field(
        None,
        ge=0,
        description="the schedule slot (0-based) the experimenter confirmed; refused (409) "
        "when the participant's next trial is another",
    )


class TlxIn(Strict):
    condition: ConditionName
    mental: int = Field(ge=0, le=100, multiple_of=5)
    physical: int = Field(ge=0, le=100, multiple_of=5)
    temporal: int = Field(ge=0, le=100, multiple_of=5)
    performance: int = Field(ge=0, le=100, multiple_of=5)
    effort: int = Field(ge=0, le=100, multiple_of=5)
    frustration: int = Field(ge=0, le=100, multiple_of=5)


class AbortIn(Strict):
    reason: str = Field(min_length=1, max_length=200, pattern=REASON_PATTERN)


class ViewPanelIn(Strict):
    """Show viser's own panel in the 3D view, or minimise it to a bar."""

    show: bool
