"""Request and response models of the console's REST API (OpenAPI at ``/docs``)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from haptwin.control.config import FIXTURE_DISTANCE_MAX_M, FIXTURE_GAIN_MAX_N

Finite = dict(allow_inf_nan=False)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ConditionIn(Strict):
    condition: Literal["none", "position", "torque"]


class WeightsIn(Strict):
    real: float = Field(ge=0.0, le=1.0, description="real channel weight, 0 to 1")
    virtual: float = Field(ge=0.0, le=1.0, description="virtual channel weight, 0 to 1")


class FixtureIn(Strict):
    gain: float = Field(ge=0.0, le=FIXTURE_GAIN_MAX_N, description="k of eq. 1 [N]")
    distance: float = Field(gt=0.0, le=FIXTURE_DISTANCE_MAX_M, description="d of eq. 1 [m]")


class ObstacleIn(Strict):
    name: str = Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_]+$")
    x: float
    y: float
    radius: float = Field(0.02, gt=0.0, le=0.1)
    height: float = Field(0.06, gt=0.0, le=0.3)


class ObstacleMove(Strict):
    x: float
    y: float
    radius: float | None = Field(None, gt=0.0, le=0.1)
    height: float | None = Field(None, gt=0.0, le=0.3)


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


class TrialIn(Strict):
    participant_seed: int = Field(0, ge=0)
    autopilot: bool = True


class StopIn(Strict):
    reason: str = Field("stopped by the experimenter", max_length=200)


class Ack(BaseModel):
    ok: bool = True
    data: dict = {}
