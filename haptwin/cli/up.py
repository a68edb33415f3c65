"""``haptwin up``: the control process on the simulation (or, with a lab config file, the two
real arms' processes) and the console server."""

from __future__ import annotations

import argparse
import dataclasses
import os
import secrets
import signal
import sys
from pathlib import Path

from haptwin.cli.link_options import add_link_options, link_from_args
from haptwin.cli.realtime_checks import realtime_checks
from haptwin.cli.realtime_checks import refusal as realtime_refusal
from haptwin.control.drivers.realtime_mode import WARNING
from haptwin.control.link.delay import LinkConfig
from haptwin.errors import ConfigError
from haptwin.runtime import dedicated_core
from haptwin.runtime.config_file import add_config_option, load_settings
from haptwin.runtime.dedicated_core import DedicatedCoreRefused
from haptwin.runtime.pacing import OVERRUN_POLICIES, PACING_MODES
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server import layout_store

#: ANSI colours of the terminal's warning line.
RED, PLAIN = "\033[1;31m", "\033[0m"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``haptwin up``."""
    p = sub.add_parser("up", help="start the simulation and the operator console")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback)")
    p.add_argument("--port", type=int, default=8000)
    given = p.add_mutually_exclusive_group()
    given.add_argument(
        "--token",
        default=None,
        help="access token; visible to every user of this machine in `ps`: prefer "
        "--token-file or $HAPTWIN_TOKEN (default: $HAPTWIN_TOKEN, else a random one)",
    )
    given.add_argument(
        "--token-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="read the access token from FILE (its first line; keep it chmod 600)",
    )
    p.add_argument(
        "--view-port",
        type=int,
        default=8001,
        help="loopback port of the 3D view's viser server (relayed at /view/)",
    )
    add_config_option(p, "Obstacles saved in the --data folder replace the file's.")
    p.add_argument(
        "--autopilot",
        action="store_true",
        help="start with the simulated operator (overrides the config file's autopilot)",
    )
    p.add_argument(
        "--pacing",
        choices=PACING_MODES,
        default=None,
        help="live loop pacing: shared (sleep, then spin; the default) or dedicated "
        "(SCHED_FIFO on a CPU of its own, never sleeping; needs root or an isolated CPU, "
        "see haptwin doctor)",
    )
    p.add_argument(
        "--overrun",
        choices=OVERRUN_POLICIES,
        default=None,
        help="what a simulated loop that keeps running late does: report it in the "
        "loop's health and the console's warning badge (the default) or latch a stop, as "
        "the robot's library does (real arms always latch)",
    )
    add_link_options(p)
    p.add_argument(
        "--confirm-motions",
        action="store_true",
        help="the simulated arms wait for the console's confirm button before each "
        "start-up motion, as real arms do (default: the simulation confirms them itself)",
    )
    p.add_argument(
        "--allow-no-rt",
        action="store_true",
        help="real arms on a machine without real-time set-up (franky-sim or a rehearsal, "
        "never with a person at the master): libfranka's kIgnore, shown in red on the "
        "console; without it, a machine that haptwin doctor --config refuses is refused",
    )
    p.add_argument(
        "--data",
        type=Path,
        default=Path("data"),
        help="folder for the study database, trial recordings and reports (default ./data)",
    )
    p.add_argument(
        "--db",
        type=Path,
        default=None,
        help="study database file (default <data>/haptwin-study.sqlite)",
    )
    p.set_defaults(func=main)


class Stopping(BaseException):
    """SIGINT or SIGTERM reached the console: stop the arms, then end."""


class StopOnSignals:
    """SIGINT and SIGTERM end ``haptwin up`` through its orderly stop.

    uvicorn captures both while it serves and, after its own shutdown, re-raises them
    with the handlers it found: ours, which raise ``Stopping`` out of ``uvicorn.run`` so
    that the arms are stopped before the process ends (the default SIGTERM would end it
    there). Before uvicorn runs, a signal raises ``Stopping`` at once; once the stop has
    begun, further signals are ignored (each control or arm process ramps itself on
    Ctrl-C anyway).
    """

    def __init__(self) -> None:
        self.stopping = False

    def install(self) -> StopOnSignals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._raise)
        return self

    def _raise(self, signum: int, _frame: object) -> None:
        if not self.stopping:
            self.stopping = True
            raise Stopping(signal.Signals(signum).name)


def access_token(args: argparse.Namespace) -> str:
    """The token ``--token``, ``--token-file``, ``$HAPTWIN_TOKEN`` give, in that order, else a
    random one; ``ConfigError`` for an unreadable or empty token file."""
    if args.token:
        return str(args.token)
    if args.token_file is not None:
        path = Path(args.token_file)
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError("--token-file", f"cannot read {path}: {exc}") from None
        token = lines[0].strip() if lines else ""
        if not token:
            raise ConfigError("--token-file", f"{path} holds no token on its first line")
        if path.stat().st_mode & 0o077:
            print(
                f"haptwin: warning: {path} is readable by other users (chmod 600 it)",
                file=sys.stderr,
            )
        return token
    return os.environ.get("HAPTWIN_TOKEN") or secrets.token_urlsafe(18)


def main(args: argparse.Namespace) -> int:
    """Run until Ctrl-C or SIGTERM; the arms are brought to a safe stop (the damped-stop
    ramp) before the process ends."""
    import uvicorn

    from haptwin.server.app import create_app

    settings = load_settings(args.config)  # a bad file: nothing has started
    token = access_token(args)
    config, lab = settings.process, settings.lab
    if lab is not None and not lab.simulated:  # simulated arms need no real-time machine
        allow = lab.allow_no_rt or getattr(args, "allow_no_rt", False)
        lab = dataclasses.replace(lab, allow_no_rt=allow)
        refused = realtime_refusal(realtime_checks())
        if refused and not lab.allow_no_rt:
            print(f"haptwin up: {refused}", file=sys.stderr, flush=True)
            return 2  # nothing has started
        if lab.allow_no_rt:
            print(f"{RED}haptwin: {WARNING}{PLAIN}", file=sys.stderr, flush=True)
    signals = StopOnSignals().install()
    if args.autopilot:
        config = dataclasses.replace(config, autopilot=True)
    # A layout registered on the real table with this data folder replaces the file's.
    layout = layout_store.load(args.data, config.sim.scene.layout)
    if layout is not config.sim.scene.layout:
        scene = dataclasses.replace(config.sim.scene, layout=layout)
        config = dataclasses.replace(config, sim=dataclasses.replace(config.sim, scene=scene))
        print(f"haptwin: the task layout registered in {args.data} replaces the file's", flush=True)
    if lab is not None:
        # simulated arms stand at the simulated table: its layout is theirs
        registered = lab.simulated or "start_hole" in layout_store.registered_points(args.data)
        lab = dataclasses.replace(lab, registered=registered)
        if not registered:
            print(
                "haptwin: the start hole is not registered on this table: the arms stop "
                "at the approach height above it and couple there. Guide the peg into it, "
                "register it (the console's layout panel, POST /api/layout/register "
                '{"point": "start_hole"}) and start again to descend into it',
                flush=True,
            )
    if getattr(args, "pacing", None) is not None:
        if lab is not None:
            raise ConfigError("--pacing", "real arms are paced by their driver (libfranka)")
        config = dataclasses.replace(config, pacing=args.pacing)
    if getattr(args, "confirm_motions", False):
        if lab is not None and not lab.simulated:
            raise ConfigError("--confirm-motions", "real arms always wait for the console's word")
        config = dataclasses.replace(config, autoconfirm=False)
    if getattr(args, "overrun", None) is not None:
        if lab is not None:
            raise ConfigError("--overrun", "real arms' loops are watched by their driver")
        config = dataclasses.replace(config, overrun=args.overrun)
    link = link_from_args(args) if hasattr(args, "delay_ms") else None
    if link is not None and (link != LinkConfig() or args.passivity != "off"):
        if lab is not None and lab.link is not None:
            raise ConfigError(
                "--delay-ms",
                "the arms talk over a network link, whose delay is its own: emulate a delay "
                "between arms that share memory",
            )
        # a lab's arms that share memory emulate it at each receiving end (arm_process)
        config = dataclasses.replace(config, link=link, passivity=args.passivity)
    if config.dedicated and (refusal := dedicated_core.options().refusal()):
        raise DedicatedCoreRefused(refusal)  # before any process starts
    if lab is None:
        supervisor = ControlSupervisor(config)
        print("haptwin: starting the control process on the simulation ...", flush=True)
    else:
        from haptwin.runtime.lab_supervisor import LabSupervisor

        supervisor = LabSupervisor(config, lab)
        arms = ", ".join(
            f"{r} {lab.arm(r).robot} at {lab.arm(r).address}" for r in supervisor.roles
        )
        kind = "simulated" if lab.simulated else "real"
        print(f"haptwin: connecting to the {kind} arms ({arms}) ...", flush=True)
        if lab.link is not None and lab.link.here != "both":
            if lab.link.here == "master":
                where = f"listening at {lab.link.listen_endpoint}"
            else:
                where = f"connecting to {lab.link.endpoint}"
            print(
                f"haptwin: this host runs the {lab.link.here} arm; the network link is {where}",
                flush=True,
            )
    app = None
    try:
        supervisor.start()
        # viser listens on loopback only; the page reaches it through /view/ (token checked).
        app = create_app(
            supervisor,
            token,
            view=args.view_port,
            host="127.0.0.1",
            data_dir=args.data,
            db_path=args.db,
            stream_clients=settings.stream_clients,
        )
        host = "127.0.0.1" if args.host in ("0.0.0.0", "") else args.host
        print(f"haptwin console: http://{host}:{args.port}/?token={token}", flush=True)
        uvicorn.run(
            app,
            host=args.host,
            port=args.port,
            log_level="warning",
            access_log=False,
            # The stream encodes each frame once for every client: compressing it for
            # each client on the event loop would undo that (a 2 KB frame, 30 a second).
            ws_per_message_deflate=False,
        )
        signals.stopping = True
    except Stopping as exc:
        print(f"haptwin: {exc} received", file=sys.stderr, flush=True)
    finally:
        signals.stopping = True
        print("haptwin: stopping the arms and the control process ...", file=sys.stderr, flush=True)
        if app is not None:
            app.state.console.close()
        supervisor.stop()
    return 0
