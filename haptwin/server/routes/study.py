"""The console's study routes: studies, participants, their trials, TLX, the report.

A study trial is run from ``POST /api/participants/{id}/next-trial``: the console sets
the trial's condition, starts it in the control process (reset to neutral, armed) and
tells the recorder which study trial it is. The database follows it from the recorder:
running when its clock starts, completed or aborted (with the control process's reason)
when it ends, its files pending until finalised, then ready (with its measures) or
failed. Abort and next-trial record an end the control process reports before the
recorder's report is in (``StudyDesk.settle``), so all three routes see one state.
"""

from __future__ import annotations

import time
from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

from haptwin.control.arm.latched import StopLatched
from haptwin.control.ipc import commands as cmd
from haptwin.errors import ConfigError, StateConflict
from haptwin.server import schemas as s
from haptwin.server.auth import Auth
from haptwin.server.console import Console
from haptwin.server.routes.errors import GUARD, SENDS, refusals
from haptwin.server.study_desk import LIVE, StudyDesk
from haptwin.study.db import StorageError
from haptwin.study.lifecycle import LifecycleError
from haptwin.study.service import NotFound
from haptwin.study.tlx import SUBSCALES

FILE_KINDS = ("parquet", "rrd", "stream")
#: Every study route: no study database here, or it cannot be written.
NO_DB = {503: "no study database here, or it cannot be read or written"}
#: A route that names a study, participant or trial: ``_guard``'s refusals.
NAMED = {
    404: "no study, participant or trial of that id",
    409: "the study's state refuses it now: a name taken, a TLX not due, a trial that "
    "cannot go to that status, a trial still armed or running; nothing changed",
    422: "invalid input (see errors), or a change the study's rules refuse",
    **NO_DB,
}
#: Those that also command the control process.
RUNS = {**SENDS, **NAMED, 503: "the control process is down, or the database fails"}


def _guard(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except NotFound as exc:
        raise HTTPException(404, detail=str(exc)) from None
    except StateConflict as exc:
        raise HTTPException(409, detail=str(exc)) from None
    except (ConfigError, LifecycleError) as exc:
        raise HTTPException(422, detail=str(exc)) from None
    except StorageError as exc:
        raise HTTPException(503, detail=str(exc)) from None


def _study_router() -> APIRouter:
    """The ``/api`` study routes, behind the console's token."""
    api = APIRouter(prefix="/api", responses=refusals(GUARD))

    def desk(c: Console) -> StudyDesk:
        if c.study is None:
            raise HTTPException(503, detail="this console runs without a study database")
        return c.study

    @api.get("/tlx/subscales")
    def tlx_subscales(c: Auth) -> list[dict]:
        """The NASA-TLX form: six subscales on a 21-point scale (0 … 100 in steps of 5)."""
        return [{"key": k, "title": t, "question": q} for k, t, q in SUBSCALES]

    @api.get("/studies", responses=refusals(NO_DB))
    def studies(c: Auth) -> list[dict]:
        return desk(c).service.studies()

    @api.post("/studies", status_code=201, responses=refusals(NAMED))
    def create_study(body: s.StudyIn, c: Auth) -> dict:
        d = desk(c)
        return _guard(
            d.service.create_study,
            body.name,
            seed=body.seed,
            trials_per_condition=body.trials_per_condition,
            notes=body.notes,
        )

    @api.get("/studies/{study_id}", responses=refusals(NAMED))
    def study(study_id: s.RowId, c: Auth) -> dict:
        return _guard(desk(c).service.study, study_id)

    @api.get("/studies/{study_id}/participants", responses=refusals(NAMED))
    def participants(study_id: s.RowId, c: Auth) -> list[dict]:
        return _guard(desk(c).service.participants, study_id)

    @api.post("/studies/{study_id}/participants", status_code=201, responses=refusals(NAMED))
    def add_participant(study_id: s.RowId, body: s.ParticipantIn, c: Auth) -> dict:
        return _guard(
            desk(c).service.add_participant,
            study_id,
            body.code,
            age=body.age,
            gender=body.gender,
            handedness=body.handedness,
        )

    @api.get("/studies/{study_id}/trials", responses=refusals(NAMED))
    def study_trials(study_id: s.RowId, c: Auth, participant: s.RowQuery = None) -> list[dict]:
        return _guard(desk(c).service.trials, study_id, participant)

    @api.get("/study-trials/{trial_id}", responses=refusals(NAMED))
    def study_trial(trial_id: s.RowId, c: Auth) -> dict:
        d = desk(c)
        out = _guard(d.service.trial, trial_id)
        out["events"] = d.service.events(trial_id)
        return out

    @api.post("/study-trials/{trial_id}/abort", responses=refusals(RUNS))
    def abort_trial(trial_id: s.RowId, body: s.AbortIn, c: Auth) -> dict:
        """Skip a pending trial (a reason is required), or stop the one that runs. A
        trial the control process has ended already keeps the end it had there (a
        completed trial stays completed)."""
        d = desk(c)
        trial = _guard(d.service.trial, trial_id)
        if trial["status"] in LIVE:
            current = c.send(cmd.GetTrial())
            if current["trial_id"] == trial["control_trial_id"] and current["state"] in LIVE:
                c.send(cmd.StopTrial(body.reason))
                current = c.send(cmd.GetTrial())  # aborted now, with the reason
            settled = _guard(d.settle, trial_id, current, c.recorder)
            if settled["status"] not in LIVE:
                return settled
            # Neither the control process nor the recorder knows its end (a control
            # process started since): close it here, with the reason.
            return _guard(d.service.finish, trial_id, "aborted", body.reason, ran=False)
        return _guard(d.service.transition, trial_id, "aborted", body.reason)

    @api.post(
        "/participants/{participant_id}/next-trial", status_code=201, responses=refusals(RUNS)
    )
    def next_trial(participant_id: s.RowId, body: s.NextTrialIn, c: Auth) -> dict:
        d = desk(c)
        c.refuse_unless_recorded()  # a full disk: 503, and nothing starts
        with d.lock, d.write_lock:
            person = _guard(d.service.participant, participant_id)
            trial = _guard(d.service.next_trial, participant_id)
            current = c.send(cmd.GetTrial())
            if trial is not None and trial["status"] in LIVE:
                # Ended in the control process, its end not yet in: it is recorded now.
                settled = _guard(d.settle, trial["id"], current, c.recorder)
                if settled["status"] in LIVE and current["trial_id"] == trial["control_trial_id"]:
                    raise HTTPException(
                        409, detail=f"trial {trial['id']} is {current['state']}; stop it first"
                    )
                if settled["status"] in LIVE:  # a control process started since
                    raise HTTPException(
                        409,
                        detail=f"trial {trial['id']} is {trial['status']} in the study but not "
                        "in the control process; abort it (with a reason) first",
                    )
                trial = _guard(d.service.next_trial, participant_id)
            if trial is None:
                raise HTTPException(409, detail=f"participant {person['code']} has run every trial")
            if body.position is not None and trial["position"] != body.position:
                raise HTTPException(
                    409,
                    detail=f"{person['code']}'s next trial is now #{trial['position'] + 1} · "
                    f"{trial['condition']}, not #{body.position + 1}: confirm it again",
                )
            if current["state"] in LIVE:
                raise HTTPException(
                    409, detail=f"trial {current['trial_id']} is {current['state']}; stop it first"
                )
            if current.get("latched"):  # a 409 before anything changes; reset first
                raise StopLatched(current["latched"])
            c.send(cmd.SetCondition(trial["condition"]))
            data = c.send(
                cmd.StartTrial(
                    participant_seed=participant_id,
                    autopilot=body.autopilot,
                    max_time_s=body.max_time_s,
                    max_armed_s=body.max_armed_s,
                    trial_id=trial["id"],  # one number: database, recording, telemetry
                )
            )
            control_id = int(data["trial_id"])
            annotation = {
                "study_trial_id": trial["id"],
                "study_id": trial["study_id"],
                "participant": person["code"],
                "condition": trial["condition"],
                "repetition": trial["repetition"],
                "attempt": trial["attempt"],
                "autopilot": body.autopilot,
            }
            files = {}
            if c.recorder is not None:
                files["folder"] = str(c.recorder.annotate(control_id, annotation))
            d.by_control_id[control_id] = trial["id"]
            try:
                return d.service.transition(
                    trial["id"],
                    "armed",
                    control_trial_id=control_id,
                    started_at=time.time(),
                    files=files,
                )
            except StorageError as exc:  # the trial cannot be kept: it does not run
                c.send(cmd.StopTrial(f"the study database cannot be written: {exc}"))
                raise HTTPException(503, detail=str(exc)) from None

    @api.get("/participants/{participant_id}/tlx", responses=refusals(NAMED))
    def tlx_state(participant_id: s.RowId, c: Auth) -> dict:
        d = desk(c)
        person = _guard(d.service.participant, participant_id)
        answered = [
            r
            for r in d.service.tlx_responses(person["study_id"])
            if r["participant_id"] == participant_id
        ]
        return {
            "due": person["tlx_due"],
            "answered": answered,
            "subscales": [{"key": k, "title": t, "question": q} for k, t, q in SUBSCALES],
        }

    @api.post("/participants/{participant_id}/tlx", status_code=201, responses=refusals(NAMED))
    def submit_tlx(participant_id: s.RowId, body: s.TlxIn, c: Auth) -> dict:
        scores = body.model_dump(exclude={"condition"})
        return _guard(desk(c).service.submit_tlx, participant_id, body.condition, scores)

    @api.get(
        "/study-trials/{trial_id}/files/{kind}",
        response_class=FileResponse,
        responses=refusals({**NAMED, 404: "no such trial, file kind or file"}),
    )
    def trial_file(trial_id: s.RowId, kind: str, c: Auth) -> FileResponse:
        if kind not in FILE_KINDS:
            raise HTTPException(404, detail=f"no file kind {kind!r}; kinds are {FILE_KINDS}")
        trial = _guard(desk(c).service.trial, trial_id)
        path = (trial.get("files") or {}).get(kind)
        if not path or not Path(path).is_file():
            raise HTTPException(404, detail=f"trial {trial_id} has no {kind} file")
        return FileResponse(path, filename=f"trial{trial_id}-{Path(path).name}")

    @api.post("/studies/{study_id}/report", responses=refusals(NAMED))
    def make_report(study_id: s.RowId, c: Auth) -> dict:
        d = desk(c)
        _guard(d.service.study, study_id)  # a 404 before the analysis stack is imported
        from haptwin.study.analysis.report import write_report

        result = write_report(d.service, study_id, d.report_dir / f"study{study_id}")
        return {
            "url": f"/reports/{study_id}/report.html",
            "completed_trials": result["completed_trials"],
            "aborted_trials": result["aborted_trials"],
        }

    return api


router = _study_router()
