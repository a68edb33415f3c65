"""The console's web server: the REST API, the telemetry stream and the page.

Every ``/api`` route and the stream need the access token: ``Authorization: Bearer
<token>``, or the cookie the page sets when opened as ``/?token=<token>``. Without it
they answer 401 before any body is read, and writes from another origin are refused
(``server.guard``). The 3D view's websocket at ``/view`` is relayed to viser's loopback
port with a per-run secret viser's own port demands (``server.scene_view``); it needs
the token or the view key derived from it (``GET /api/view`` gives it), because the page
frames the view from its partner loopback name, where the cookie does not go. Invalid
input is a 422 with a message, and a command the control process refuses is a 422 too;
in both cases nothing changed. While a stop is latched, what could move an arm (a
trial's start, the autopilot, the hand) is a 409 naming what latched (``{"detail": ...,
"latched": [...]}``): reset first. When the control process is down, commands are a 503;
``POST /api/control/restart`` starts a new one in the damped stop.
"""

from __future__ import annotations

import asyncio
import functools
import time
from pathlib import Path

import viser
import websockets
from fastapi import (
    APIRouter,
    FastAPI,
    HTTPException,
    Request,
    WebSocket,
    WebSocketDisconnect,
)
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, RedirectResponse

from haptwin.control.ipc import commands as cmd
from haptwin.control.latched import StopLatched
from haptwin.errors import ConfigError, HaptwinError
from haptwin.runtime.supervisor import (
    ControlProcessDown,
    ControlSupervisor,
    StillRunning,
)
from haptwin.server import schemas as s
from haptwin.server.auth import COOKIE, Auth, presented
from haptwin.server.auth import token_from as _token_of
from haptwin.server.console import Console
from haptwin.server.guard import ConsoleGuard
from haptwin.server.scene_view import (
    SECRET_HEADER,
    SceneView,
    partner_origin,
    view_key,
)
from haptwin.server.state_view import row_state
from haptwin.server.study_routes import study_router

WEB_DIR = Path(__file__).resolve().parent.parent / "web"
VISER_CLIENT = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
STREAM_HZ = 30.0


@functools.cache
def _viser_page() -> str:
    """viser's client page with the console's frame cap (web/view-throttle.js) and its
    bridge to the page (web/view-bridge.js: the key, the panel, the connection) run first."""
    scripts = "".join(
        f"<script>{(WEB_DIR / name).read_text()}</script>"
        for name in ("view-throttle.js", "view-bridge.js")
    )
    return VISER_CLIENT.read_text().replace("<head>", f"<head>\n{scripts}", 1)


def create_app(
    supervisor: ControlSupervisor,
    token: str,
    view: bool | int = False,
    host: str = "127.0.0.1",
    data_dir: Path | None = None,
    db_path: Path | None = None,
) -> FastAPI:
    """The console app around a started ``supervisor``.

    ``view``: ``False`` for no 3D view, ``True`` for one on any free port, or its port.
    ``data_dir``: where the study database, trial recordings and reports live; ``None``
    runs without recording or studies. ``db_path``: the study database elsewhere than
    ``data_dir/haptwin-study.sqlite``.
    """
    console = Console(supervisor, token, None, data_dir, db_path)
    if view is not False:
        console.view = SceneView(
            console.reader.latest,
            supervisor.config.sim,
            host=host,
            port=0 if view is True else int(view),
            move_obstacle=console.move_obstacle,
            hand_target=console.hand_target,
        )
        console.refresh_view()
    app = FastAPI(title="haptwin console", version="0.1.0", description=__doc__)
    app.state.console = console
    app.add_middleware(ConsoleGuard, check=console.check, view_check=console.check_view)

    api = APIRouter(prefix="/api")

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
        # Without the offending input: it may be NaN, which JSON cannot carry.
        errors = [
            {"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
            for e in exc.errors()
        ]
        return JSONResponse(status_code=422, content={"detail": errors})

    @app.exception_handler(ConfigError)
    async def config_error(_: Request, exc: ConfigError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": str(exc)})

    @app.exception_handler(StopLatched)
    async def stop_latched(_: Request, exc: StopLatched) -> JSONResponse:
        return JSONResponse(status_code=409, content={"detail": str(exc), "latched": exc.latched})

    @api.get("/health")
    def health(c: Auth) -> dict:
        status = c.supervisor.status()
        storage = c.storage()
        return {
            "ok": status["alive"] and storage["ok"],
            "control": status,
            "latched": c.supervisor.latched(),
            "storage": storage,
        }

    @api.post("/control/restart")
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

    @api.get("/state")
    def state(c: Auth) -> dict:
        out = c.latest()
        out["obstacles"] = [o.model_dump() for o in c.obstacles.values()]
        out["control_alive"] = c.supervisor.alive
        out["trial"] = c.trials[max(c.trials)] if c.trials else None
        return out

    @api.put("/condition")
    def set_condition(body: s.ConditionIn, c: Auth) -> s.Ack:
        return s.Ack(data=c.send(cmd.SetCondition(body.condition)))

    @api.put("/weights")
    def set_weights(body: s.WeightsIn, c: Auth) -> s.Ack:
        return s.Ack(data=c.send(cmd.SetWeights(body.real, body.virtual)))

    @api.put("/fixture")
    def set_fixture(body: s.FixtureIn, c: Auth) -> s.Ack:
        data = c.send(cmd.SetFixture(body.gain, body.distance))
        c.fixture_distance = body.distance
        c.refresh_view()
        return s.Ack(data=data)

    @api.get("/obstacles")
    def obstacles(c: Auth) -> list[s.ObstacleOut]:
        return list(c.obstacles.values())

    @api.post("/obstacles", status_code=201)
    def add_obstacle(body: s.ObstacleIn, c: Auth) -> s.ObstacleOut:
        c.send(cmd.AddObstacle(body.name, body.x, body.y, body.radius, body.height))
        c.obstacles[body.name] = s.ObstacleOut(**body.model_dump())
        c.refresh_view()
        return c.obstacles[body.name]

    @api.put("/obstacles/{name}")
    def move_obstacle(name: str, body: s.ObstacleMove, c: Auth) -> s.ObstacleOut:
        if name not in c.obstacles:
            raise HTTPException(404, detail=f"no obstacle named {name!r}")
        c.send(cmd.MoveObstacle(name, body.x, body.y, body.radius, body.height))
        old = c.obstacles[name]
        c.obstacles[name] = s.ObstacleOut(
            name=name,
            x=body.x,
            y=body.y,
            radius=old.radius if body.radius is None else body.radius,
            height=old.height if body.height is None else body.height,
        )
        c.refresh_view()
        return c.obstacles[name]

    @api.delete("/obstacles/{name}")
    def remove_obstacle(name: str, c: Auth) -> s.Ack:
        if name not in c.obstacles:
            raise HTTPException(404, detail=f"no obstacle named {name!r}")
        data = c.send(cmd.RemoveObstacle(name))
        del c.obstacles[name]
        c.refresh_view()
        return s.Ack(data=data)

    @api.get("/view")
    def view_info(c: Auth) -> dict:
        if c.view is None:
            raise HTTPException(404, detail="this console runs without a 3D view")
        return {"port": c.view.port, "key": view_key(c.token)}

    @api.put("/autopilot")
    def set_autopilot(body: s.AutopilotIn, c: Auth) -> s.Ack:
        return s.Ack(data=c.send(cmd.SetAutopilot(body.on)))

    @api.put("/hand")
    def set_hand(body: s.HandTargetIn, c: Auth) -> s.Ack:
        return s.Ack(data=c.send(cmd.SetHandTarget(body.x, body.y, body.z)))

    @api.post("/trials", status_code=201)
    def start_trial(body: s.TrialIn, c: Auth) -> dict:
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

    @api.post("/trials/current/stop")
    def stop_trial(c: Auth, body: s.StopIn | None = None) -> s.Ack:
        return s.Ack(data=c.send(cmd.StopTrial((body or s.StopIn()).reason)))

    @api.get("/trials")
    def trials(c: Auth) -> list[dict]:
        return list(c.trials.values())

    @api.get("/trials/{trial_id}")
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

    @api.get("/recorder")
    def recorder(c: Auth) -> dict:
        if c.recorder is None:
            raise HTTPException(404, detail="this console runs without recording")
        return c.recorder.status

    @api.post("/estop")
    def estop(c: Auth) -> s.Ack:
        return s.Ack(data=c.send(cmd.EStop()))

    @api.post("/reset")
    def reset(c: Auth) -> s.Ack:
        return s.Ack(data=c.send(cmd.Reset()))

    @api.post("/confirm/{phase}")
    def confirm_motion(phase: str, c: Auth) -> s.Ack:
        """Real arms: start the start-up motion ``phase`` an arm waits for (see /health,
        ``control.arms.<role>.awaiting``); the operator's hands are off the master."""
        return s.Ack(data=c.send(cmd.ConfirmMotion(phase)))

    app.include_router(api)
    app.include_router(study_router())

    @app.websocket("/api/stream")
    async def stream(ws: WebSocket) -> None:
        if not console.check(presented(ws, query=True)[0]):
            await ws.close(code=4401)
            return
        await ws.accept()
        try:
            while True:
                row = console.reader.latest()
                message = row_state(row) if row is not None else {}
                message["control_alive"] = console.supervisor.alive
                message["trial"] = console.trial_info(message.get("trial_id", 0))
                message["obstacles"] = [o.model_dump() for o in console.obstacles.values()]
                await ws.send_json(message)
                await asyncio.sleep(1.0 / STREAM_HZ)
        except (WebSocketDisconnect, RuntimeError):
            return

    @app.get("/", response_model=None)
    def page(request: Request, token: str | None = None) -> object:
        if token is not None:
            if not console.check(token):
                return HTMLResponse("<h1>Wrong access token</h1>", status_code=401)
            response = RedirectResponse("/", status_code=303)  # the token leaves the URL
            response.set_cookie(COOKIE, token, httponly=True, samesite="strict")
            return response
        if not console.check(request.cookies.get(COOKIE)):
            return HTMLResponse(
                "<h1>haptwin</h1><p>Open the address <code>haptwin up</code> printed "
                "(it carries the access token).</p>",
                status_code=401,
            )
        return FileResponse(WEB_DIR / "index.html")

    @app.get("/study", response_model=None)
    def study_page(request: Request) -> object:
        """Studies, participants, trials and downloads, the TLX form, the report."""
        if not console.check(request.cookies.get(COOKIE)):
            return HTMLResponse("<p>missing or wrong access token</p>", status_code=401)
        return FileResponse(WEB_DIR / "study.html")

    @app.get("/reports/{study_id}/{name}", response_model=None)
    def report_file(study_id: int, name: str, request: Request) -> object:
        if not console.check(_token_of(request)) or console.study is None:
            return HTMLResponse("<p>missing or wrong access token</p>", status_code=401)
        folder = (console.study.report_dir / f"study{study_id}").resolve()
        path = (folder / name).resolve()
        if path.parent != folder or not path.is_file():
            raise HTTPException(404, detail=f"no report file {name!r}; make the report first")
        return FileResponse(path)

    @app.get("/view/", response_model=None)
    def view_page(request: Request) -> object:
        """viser's own client page. It holds nothing of the run and changes nothing: what
        it shows comes over the websocket, which needs the token or the view key. Only
        the console's page (same origin, or the partner loopback name) may frame it."""
        if console.view is None:
            raise HTTPException(404, detail="this console runs without a 3D view")
        framer = partner_origin(request.headers.get("host"), request.url.scheme)
        return HTMLResponse(
            _viser_page(),
            headers={
                "Content-Security-Policy": f"frame-ancestors 'self' {framer or ''}".strip(),
                "Referrer-Policy": "no-referrer",
                "Cache-Control": "no-store",
            },
        )

    @app.websocket("/view")
    @app.websocket("/view/")
    async def view_socket(ws: WebSocket) -> None:
        """Relay between the browser and viser's loopback-only websocket server.

        ``server.guard`` has checked the token (or the view key) and the ``Origin``; viser
        accepts the relay's connection only because it presents the view's per-run secret.
        """
        admitted = console.check(presented(ws, query=True)[0]) or console.check_view(
            ws.query_params.get("key")
        )
        if not admitted or console.view is None:
            await ws.close(code=4401)
            return
        offered = ws.scope.get("subprotocols") or []
        await ws.accept(subprotocol=offered[0] if offered else None)
        upstream_url = f"ws://127.0.0.1:{console.view.port}"
        async with websockets.connect(
            upstream_url,
            subprotocols=offered,
            additional_headers={SECRET_HEADER: console.view.secret},
            max_size=None,
        ) as up:

            async def browser_to_viser() -> None:
                while True:
                    message = await ws.receive()
                    if message["type"] == "websocket.disconnect":
                        return
                    payload = message.get("bytes") or message.get("text")
                    if payload is not None:
                        await up.send(payload)

            async def viser_to_browser() -> None:
                async for payload in up:
                    if isinstance(payload, bytes):
                        await ws.send_bytes(payload)
                    else:
                        await ws.send_text(payload)

            tasks = [
                asyncio.create_task(browser_to_viser()),
                asyncio.create_task(viser_to_browser()),
            ]
            try:
                await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            finally:
                for task in tasks:
                    task.cancel()

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> FileResponse:
        return FileResponse(WEB_DIR / "favicon.svg", media_type="image/svg+xml")

    @app.get("/web/{name}", response_model=None)
    def asset(name: str) -> object:
        path = (WEB_DIR / name).resolve()
        if path.parent != WEB_DIR or not path.is_file():
            raise HTTPException(404)
        return FileResponse(path)

    return app


__all__ = ["HaptwinError", "create_app"]
