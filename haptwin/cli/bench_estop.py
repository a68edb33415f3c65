"""``haptwin bench``'s e-stop figure: how long a press takes to latch under stream load.

The console runs as ``haptwin up`` serves it, in its own process, on the simulation
(overrun reported, not latched). Another process holds ``n`` telemetry stream clients that read
every message, as pages would. This process presses: it sends ``POST /api/estop`` and
reads the telemetry ring until the first row that shows the latch on both arms; the
time between is the latency [ms]. Between presses it resets, waits for the rows to show
no stop and then a random 50–250 ms, so that presses fall anywhere in the stream's
cycle. Also measured: the e-stop's response time, ``GET /api/state``'s, the messages
each stream client received per second (30 is every frame) and the CPU the console's
process used per second meanwhile (on a starved machine, what it got).
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import random
import signal
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from haptwin.control.ipc.ring import TelemetryReader, TelemetryRing
from haptwin.runtime.supervisor import row_latched

TOKEN = "bench-estop-token"
#: Stream clients of each run, and presses per run (``--quick``: enough to show that each
#: run works, not its percentiles; a p99 needs the 30).
CLIENTS = (0, 16, 50)
PRESSES, QUICK_PRESSES = 30, 4


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _hold_streams(url: str, n: int, ready, stop) -> None:
    """``n`` stream clients reading every message until ``stop``; sends back
    ``"connected"`` once each has its first message (or why one could not), then the
    messages each received and the seconds they were all connected."""
    from websockets.asyncio.client import connect

    async def client(counts: list[int], i: int, connected: asyncio.Event) -> None:
        # No proxy, no compression (the console sends none), no pings: a loaded machine
        # answering late must not end the run.
        async with connect(
            url, proxy=None, compression=None, open_timeout=300, ping_interval=None
        ) as ws:
            await ws.recv()
            counts[i] += 1
            connected.set()
            async for _ in ws:
                counts[i] += 1

    async def main() -> None:
        counts = [0] * n
        events = [asyncio.Event() for _ in range(n)]
        tasks = [asyncio.create_task(client(counts, i, events[i])) for i in range(n)]
        waiting = asyncio.ensure_future(asyncio.gather(*(e.wait() for e in events)))
        await asyncio.wait([waiting, *tasks], return_when=asyncio.FIRST_COMPLETED)
        failed = [t for t in tasks if t.done()]
        if failed:
            waiting.cancel()
            ready.send(f"a client ended: {failed[0].exception()!r}")
            return
        start = time.monotonic()
        ready.send("connected")
        while not stop.is_set():
            await asyncio.sleep(0.1)
        seconds = time.monotonic() - start
        got = list(counts)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        ready.send((got, seconds))

    asyncio.run(main())


def _serve(port: int, view_port: int, folder: str, stream_clients: int) -> None:
    """The console as ``haptwin up`` serves it (``cli.up``), on the simulation with overrun
    reported, its control process given minutes to start on a loaded machine."""
    # The 3D view's banner and any other output must not mix with the bench's JSON.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    import uvicorn

    from haptwin.runtime.process import ProcessConfig
    from haptwin.runtime.supervisor import ControlSupervisor
    from haptwin.server.app import create_app

    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    app = None
    try:
        supervisor.start(timeout=900)
        app = create_app(
            supervisor,
            TOKEN,
            view=view_port,
            data_dir=Path(folder) / "data",
            stream_clients=stream_clients,
        )
        uvicorn.run(
            app,
            host="127.0.0.1",
            port=port,
            log_level="warning",
            access_log=False,
            ws_per_message_deflate=False,  # as haptwin up serves it
        )
    finally:
        if app is not None:
            app.state.console.close()
        supervisor.stop()


class _Console:
    """The console in its own process, with the e-stop's client around it."""

    def __init__(self, folder: Path, stream_clients: int) -> None:
        import httpx

        self.port = _free_port()
        self.proc = mp.get_context("spawn").Process(
            target=_serve,
            args=(self.port, _free_port(), str(folder), stream_clients),
            name="haptwin-bench-console",
        )
        self.proc.start()
        self.http = httpx.Client(
            base_url=f"http://127.0.0.1:{self.port}",
            headers={"Authorization": f"Bearer {TOKEN}"},
            timeout=30.0,
        )
        self.url = f"ws://127.0.0.1:{self.port}/api/stream?token={TOKEN}"

    def wait_up(self, timeout: float = 1200.0) -> TelemetryRing:
        import httpx

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not self.proc.is_alive():
                raise RuntimeError(f"the console ended during start-up ({self.proc.exitcode})")
            try:
                health = self.http.get("/api/health").json()
                if health["control"]["alive"] and health["control"]["ring"]:
                    # The console's process (spawned from here) shares this
                    # process's resource tracker, and removes the ring itself.
                    return TelemetryRing.attach(health["control"]["ring"])
            except (httpx.HTTPError, KeyError, ValueError):
                pass
            time.sleep(0.5)
        raise RuntimeError("the console did not start in time")

    def close(self) -> None:
        """Stop the console as Ctrl-C would: its arms ramp down, its process ends."""
        self.http.close()
        if self.proc.is_alive():
            os.kill(self.proc.pid, signal.SIGINT)
            self.proc.join(120)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(10)


def _until_clear(console: _Console, reader: TelemetryReader, timeout: float = 300.0) -> int:
    """Reset until the newest row shows no stop: a reset while an arm still moves may
    latch ``startup`` again (``SimSession``), and a loaded machine runs it slowly. A
    control process that stopped itself (its console's heartbeat came late) is
    restarted; returns how many were."""
    deadline = time.monotonic() + timeout
    said, restarts = "", 0
    while time.monotonic() < deadline:
        response = console.http.post("/api/reset")
        said = f"{response.status_code} {response.text[:200]}"
        if response.status_code == 503 and "restart it" in response.text:
            restarted = console.http.post("/api/control/restart", timeout=900.0)
            restarts += restarted.status_code == 200
            continue
        settle = time.monotonic() + 3.0
        while time.monotonic() < min(settle, deadline):
            if not row_latched(reader.latest()):
                return restarts
            time.sleep(0.01)
    latched = row_latched(reader.latest())
    raise RuntimeError(f"the resets did not clear the stop ({latched}; last reset: {said})")


def _press(console: _Console, reader: TelemetryReader) -> tuple[float, float]:
    """One e-stop: (request sent → first latched row, request sent → response) [ms]."""
    answered: list[float] = []

    def post(start: float) -> None:
        response = console.http.post("/api/estop")
        answered.append((time.perf_counter() - start) * 1e3)
        response.raise_for_status()

    start = time.perf_counter()
    sender = threading.Thread(target=post, args=(start,))
    sender.start()
    while "estop" not in row_latched(reader.latest()):
        if time.perf_counter() - start > 30.0:
            raise RuntimeError("no latched row within 30 s of an e-stop")
        time.sleep(0.0002)
    latched = (time.perf_counter() - start) * 1e3
    sender.join(60)
    return latched, answered[0] if answered else float("nan")


def _cpu_s(pid: int) -> float:
    """CPU time [s] process ``pid`` has used, all its threads (``/proc/<pid>/stat``)."""
    with open(f"/proc/{pid}/stat") as f:
        stat = f.read()
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stats(samples: list[float]) -> dict:
    a = np.asarray(samples)
    return {
        "p50": round(float(np.percentile(a, 50)), 2),
        "p99": round(float(np.percentile(a, 99)), 2),
        "max": round(float(a.max()), 2),
    }


def estop_latency(clients: tuple[int, ...] = CLIENTS, presses: int = PRESSES) -> dict[str, Any]:
    """The e-stop's latency [ms] (p50, p99, max) with each count of stream clients, its
    response time, ``GET /api/state``'s and the stream's messages per client per second;
    the machine's load average before and after."""
    ctx = mp.get_context("spawn")
    rng = random.Random(0)
    out: dict[str, Any] = {"presses": presses, "load_average_before": os.getloadavg()}
    figures: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="haptwin-bench-estop-") as folder:
        console = _Console(Path(folder), max(max(clients), 1))
        try:
            ring = console.wait_up()
            reader = TelemetryReader(ring)
            for n in clients:
                ready, back = ctx.Pipe()
                stop = ctx.Event()
                holder = None
                if n:
                    holder = ctx.Process(
                        target=_hold_streams, args=(console.url, n, back, stop), daemon=True
                    )
                    holder.start()
                    said = ready.recv() if ready.poll(600) else "none within 600 s"
                    if said != "connected":
                        raise RuntimeError(f"{n} stream clients did not connect: {said}")
                latency, response, state, restarts = [], [], [], 0
                cpu, wall = _cpu_s(console.proc.pid), time.monotonic()
                for _ in range(presses):
                    restarts += _until_clear(console, reader)
                    time.sleep(rng.uniform(0.05, 0.25))
                    latched, answered = _press(console, reader)
                    latency.append(latched)
                    response.append(answered)
                    start = time.perf_counter()
                    console.http.get("/api/state").raise_for_status()
                    state.append((time.perf_counter() - start) * 1e3)
                figure = {
                    "estop_ms": _stats(latency),
                    "response_ms": _stats(response),
                    "state_ms": _stats(state),
                    # control processes that stopped themselves (a late heartbeat) and
                    # were restarted between presses: the machine was starved
                    "control_restarts": restarts,
                    # the console process's CPU use meanwhile (its control process apart)
                    "console_cpu_s_per_s": round(
                        (_cpu_s(console.proc.pid) - cpu) / (time.monotonic() - wall), 3
                    ),
                }
                if holder is not None:
                    stop.set()
                    got, seconds = ready.recv() if ready.poll(120) else ([], 0.0)
                    holder.join(30)
                    if got and seconds > 0:
                        rates = np.asarray(got) / seconds
                        figure["stream_msgs_per_client_s"] = {
                            "min": round(float(rates.min()), 1),
                            "p50": round(float(np.median(rates)), 1),
                        }
                figures[str(n)] = figure
            ring.close()
        finally:
            console.close()
    out["estop_latency_ms"] = {n: f["estop_ms"] for n, f in figures.items()}
    out["by_clients"] = figures
    out["load_average_after"] = os.getloadavg()
    out["target"] = {"estop_latency_ms.50.p99": 100.0}
    return out
