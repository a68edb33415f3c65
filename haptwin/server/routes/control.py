"""The control routes: health, the control process, the state, the coupling's
condition, weights and fixture, the operator's hand and autopilot, e-stop, reset and
the start-up motions of real arms."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from haptwin.control.ipc import commands as cmd
from haptwin.runtime.supervisor import ControlProcessDown, StillRunning
from haptwin.server import schemas as s
from haptwin.server.auth import Auth
from haptwin.server.routes.errors import DESIGN, GUARD, SENDS, refusals

router = APIRouter(prefix="/api", responses=refusals(GUARD))
NO_TELEMETRY = {503: "no telemetry yet (the control process is starting or down)"}


@router.get("/health")
def health(c: Auth) -> dict:
    status = c.supervisor.status()
    storage = c.storage()
    return {
        "ok": status["alive"] and storage["ok"],
        "control": status,
        "latched": c.supervisor.latched(),
        "storage": storage,
    }


@router.post(
    "/control/restart",
    responses=refusals({409: "a control process runs", 503: "it could not be started"}),
)
def restart_control(c: Auth) -> dict:
    """A new control process after the last one was lost: arms in the damped stop,
    reset required. 409 while one runs."""
    try:
        status = c.supervisor.restart()
    except StillRunning as exc:
        raise HTTPException(409, detail=str(exc)) from None
    except ControlProcessDown as exc:
        raise HTTPException(503, detail=str(exc)) from None
    return {"control": status, "latched": c.supervisor.latched()}


@router.get("/state", responses=refusals(NO_TELEMETRY))
def state(c: Auth) -> dict:
    out = c.latest()
    out["obstacles"] = [o.model_dump() for o in c.obstacles.values()]
    out["control_alive"] = c.supervisor.alive
    out["trial"] = c.trials[max(c.trials)] if c.trials else None
    return out


@router.put("/condition", responses=refusals({**SENDS, **DESIGN}))
def set_condition(body: s.ConditionIn, c: Auth) -> s.Ack:
    c.refuse_during_a_study_trial()
    return s.Ack(data=c.send(cmd.SetCondition(body.condition)))


@router.put("/weights", responses=refusals({**SENDS, **DESIGN}))
def set_weights(body: s.WeightsIn, c: Auth) -> s.Ack:
    c.refuse_during_a_study_trial()
    return s.Ack(data=c.send(cmd.SetWeights(body.real, body.virtual)))


@router.put("/fixture", responses=refusals({**SENDS, **DESIGN}))
def set_fixture(body: s.FixtureIn, c: Auth) -> s.Ack:
    c.refuse_during_a_study_trial()
    data = c.send(cmd.SetFixture(body.gain, body.distance))
    c.fixture_distance = body.distance
    c.refresh_view()
    return s.Ack(data=data)


@router.get("/link")
def get_link(c: Auth) -> dict:
    """The simulated link's settings (``None`` with real arms) and what each receiving
    side measures of it (``None`` before the first telemetry row)."""
    try:
        measured = c.latest()["link"]
    except HTTPException:
        measured = None
    return {"settings": c.link_settings(), "measured": measured}


@router.put("/link", responses=refusals({**SENDS, **DESIGN}))
def set_link(body: s.LinkIn, c: Auth) -> s.Ack:
    """New delay, jitter, loss and passivity mode for the simulated link: the sides are
    rebuilt on it and the arms align from where they stand, latched faults kept. 422
    while a trial is armed or running, and with real arms."""
    c.refuse_during_a_study_trial()
    return s.Ack(data=c.send(cmd.SetLink(body.delay_ms, body.jitter_ms, body.loss, body.passivity)))


@router.post("/link/outage", responses=refusals(SENDS))
def link_outage(body: s.OutageIn, c: Auth) -> s.Ack:
    """A fault drill: the link between the arms delivers nothing for ``seconds``, as a
    cable pulled and plugged back in. Both arms' watchdogs stop them (``stale_packet``,
    latched) and a live trial aborts; a reset couples them again. Simulated arms and a
    lab's arm processes alike. 409 during a study's trial, whose participant it would
    stop."""
    c.refuse_during_a_study_trial()
    return s.Ack(data=c.send(cmd.LinkOutage(body.seconds)))


@router.put("/autopilot", responses=refusals(SENDS))
def set_autopilot(body: s.AutopilotIn, c: Auth) -> s.Ack:
    return s.Ack(data=c.send(cmd.SetAutopilot(body.on)))


@router.put("/hand", responses=refusals(SENDS))
def set_hand(body: s.HandTargetIn, c: Auth) -> s.Ack:
    return s.Ack(data=c.send(cmd.SetHandTarget(body.x, body.y, body.z)))


@router.post("/estop", responses=refusals(SENDS))
def estop(c: Auth) -> s.Ack:
    return s.Ack(data=c.send(cmd.EStop()))


@router.post("/reset", responses=refusals(SENDS))
def reset(c: Auth) -> s.Ack:
    return s.Ack(data=c.send(cmd.Reset()))


@router.post("/confirm/{phase}", responses=refusals(SENDS))
def confirm_motion(phase: s.MotionName, c: Auth) -> s.Ack:
    """Real arms: start the start-up motion ``phase`` an arm waits for (see /health,
    ``control.arms.<role>.awaiting``); the operator's hands are off the master."""
    return s.Ack(data=c.send(cmd.ConfirmMotion(phase)))
