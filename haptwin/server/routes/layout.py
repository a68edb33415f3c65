"""The layout routes: the task's layout, and its registration on the real table with the
slave's measured peg tip (``task.registration``), saved in the data folder for the next
start of ``haptwin up``."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import TrialState, field
from haptwin.server import layout_store
from haptwin.server import schemas as s
from haptwin.server.auth import Auth
from haptwin.server.routes.errors import GUARD, SENDS, refusals
from haptwin.task.registration import points_of, registered

router = APIRouter(prefix="/api", responses=refusals(GUARD))

#: What the console says about a registration: when it acts.
NEXT_START = "saved in the data folder; haptwin up uses it from its next start with this --data"


@router.get("/layout")
def layout(c: Auth) -> dict:
    """The layout the arms run now and, when one was registered since, the next one."""
    return {
        "points": points_of(c.layout),
        "registered": points_of(c.registered) if c.registered is not None else None,
    }


@router.post(
    "/layout/register",
    responses=refusals(
        {
            **SENDS,
            409: "a trial is armed or running: stop it first",
            422: "invalid input, a place the layout refuses, or no data folder",
            503: "no telemetry yet, or the control process is down",
        }
    ),
)
def register(body: s.RegisterIn, c: Auth) -> dict:
    """Take the slave's measured peg tip as ``body.point``'s place. 409 during a trial,
    422 for a place the layout refuses or without a data folder; nothing changes then."""
    if c.data_dir is None:
        raise HTTPException(422, detail="the console has no data folder (--data) to save in")
    row = c.reader.latest()
    if row is None:
        raise HTTPException(503, detail="no telemetry yet")
    # The control process's word, not the latest row: a trial armed a moment ago may
    # not be in the telemetry yet.
    if c.send(cmd.GetTrial())["state"] in (TrialState.ARMED.label, TrialState.RUNNING.label):
        raise HTTPException(409, detail="a trial is armed or running: stop it first")
    tip = field(row, "x_s")
    new = registered(c.registered or c.layout, body.point, tip)  # ConfigError: 422
    layout_store.save(c.data_dir, new, body.point)
    c.registered = new
    return {
        "point": body.point,
        "tip": [float(v) for v in tip],
        "registered": points_of(new),
        "takes_effect": NEXT_START,
    }
