"""The trial routes: start (numbered by the study database when there is one), stop,
list, one trial with its recording, and the recorder's status."""

from __future__ import annotations

import time

from fastapi import APIRouter, HTTPException

from haptwin.control.ipc import commands as cmd
from haptwin.server import schemas as s
from haptwin.server.auth import Auth

router = APIRouter(prefix="/api")


@router.post("/trials", status_code=201)
def start_trial(body: s.TrialIn, c: Auth) -> dict:
    c.refuse_unless_recorded()  # a full disk: 503, and nothing starts
    number = c.study.service.take_trial_number() if c.study is not None else None
    data = c.send(
        cmd.StartTrial(
            body.participant_seed, body.autopilot, max_armed_s=body.max_armed_s, trial_id=number
        )
    )
    # Real arms have no simulated operator: their process says it ignored the flag.
    autopilot = bool(data.get("autopilot", body.autopilot))
    trial = {
        "id": data["trial_id"],
        "participant_seed": body.participant_seed,
        "autopilot": autopilot,
        "max_time_s": cmd.StartTrial.max_time_s,
        "started_at": time.time(),
    }
    c.trials[trial["id"]] = trial
    if c.recorder is not None:
        c.recorder.annotate(
            trial["id"],
            {"participant_seed": body.participant_seed, "autopilot": autopilot},
        )
    return trial


@router.post("/trials/current/stop")
def stop_trial(c: Auth, body: s.StopIn | None = None) -> s.Ack:
    return s.Ack(data=c.send(cmd.StopTrial((body or s.StopIn()).reason)))


@router.get("/trials")
def trials(c: Auth) -> list[dict]:
    return list(c.trials.values())


@router.get("/trials/{trial_id}")
def trial(trial_id: int, c: Auth) -> dict:
    if trial_id not in c.trials:
        raise HTTPException(404, detail=f"no trial {trial_id}")
    out = dict(c.trials[trial_id])
    if trial_id == max(c.trials):
        out["state"] = c.latest()["trial_state"]
    finished = c.recorder.finished.get(trial_id) if c.recorder is not None else None
    if finished is not None:
        out.update(
            state=finished.status,
            reason=finished.reason,
            files=finished.files,
            measures=finished.measures,
            recorded_rows=finished.rows,
        )
    return out


@router.get("/recorder")
def recorder(c: Auth) -> dict:
    if c.recorder is None:
        raise HTTPException(404, detail="this console runs without recording")
    return c.recorder.status
