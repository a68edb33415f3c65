"""The console's web server: the REST API, the telemetry stream and the page.

Every ``/api`` route and the stream need the access token: ``Authorization: Bearer
<token>``, or the cookie the page sets when opened as ``/?token=<token>``. Without it
they answer 401 before any body is read, and writes from another origin are refused
(``server.guard``). The 3D view's websocket at ``/view`` is relayed to viser's loopback
port with a per-run secret viser's own port demands (``server.scene_view``); it needs
the token or the view key derived from it (``GET /api/view`` gives it), because the page
frames the view from its partner loopback name, where the cookie does not go. Invalid
input is a 422 with a message, and so is a command the control process refuses for its
content (an obstacle off the table); a request refused for the state it meets (a trial
armed or none running, a name taken, a TLX not due: ``errors.StateConflict``) is a 409;
in every case nothing changed. While a stop is latched, what could move an arm (a
trial's start, the autopilot, the hand) is a 409 naming what latched (``{"detail": ...,
"latched": [...]}``): reset first. When the control process is down, commands are a 503;
``POST /api/control/restart`` starts a new one in the damped stop.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI

from haptwin.errors import HaptwinError
from haptwin.runtime.config_file import STREAM_CLIENTS
from haptwin.runtime.supervisor_base import Supervisor
from haptwin.server.console import Console
from haptwin.server.guard import ConsoleGuard
from haptwin.server.routes import (
    control,
    obstacles,
    pages,
    participant,
    replay,
    stream,
    study,
    trials,
)
from haptwin.server.routes import layout as layout_routes
from haptwin.server.routes import view as view_routes
from haptwin.server.routes.errors import install_error_handlers
from haptwin.server.scene_view import SceneView


def create_app(
    supervisor: Supervisor,
    token: str,
    view: bool | int = False,
    host: str = "127.0.0.1",
    data_dir: Path | None = None,
    db_path: Path | None = None,
    stream_clients: int = STREAM_CLIENTS,
) -> FastAPI:
    """The console app around a started ``supervisor``.

    ``view``: ``False`` for no 3D view, ``True`` for one on any free port, or its port.
    ``data_dir``: where the study database, trial recordings and reports live; ``None``
    runs without recording or studies. ``db_path``: the study database elsewhere than
    ``data_dir/haptwin-study.sqlite``. ``stream_clients``: the telemetry stream's
    clients served at once (``[console] stream_clients``).
    """
    console = Console(supervisor, token, None, data_dir, db_path, stream_clients)
    if view is not False:
        console.view = SceneView(
            console.reader.latest,
            supervisor.config.sim,
            host=host,
            port=0 if view is True else int(view),
            move_obstacle=console.move_obstacle,
            hand_target=console.hand_target,
            watched=console.pages.someone_looks,
        )
        console.refresh_view()
    app = FastAPI(title="haptwin console", version="0.1.0", description=__doc__)
    app.state.console = console
    app.add_middleware(
        ConsoleGuard,
        check=console.check,
        view_check=console.check_view,
        participant_check=console.check_participant,
    )

    install_error_handlers(app)
    for router in (
        control.router,
        obstacles.router,
        layout_routes.router,
        trials.router,
        view_routes.api_router,
        study.router,
        replay.router,
        stream.router,
        view_routes.router,
        participant.router,
        pages.router,
    ):
        app.include_router(router)
    return app


__all__ = ["HaptwinError", "create_app"]
