"""``haptwin bench``: what the loop costs and how well it keeps time, as one JSON object.

Measured in one run: per-condition compute of both sides' tick, the simulated
world's step, a whole batch trial, a live control process for ``seconds`` with a
reader process polling its telemetry at 60 Hz, once in each pacing mode (shared, then
dedicated-core where the machine allows it, else the reason it does not; side by side
in ``pacing_modes``), the telemetry ring's write, and (not with ``--quick``) a whole
simulated study, ``haptwin study --simulated 6 --jobs 2`` (6 × 3 × 3 trials with their
logs, ``.rrd`` files, TLX model, analysis and report), by its wall time, and the
e-stop's latency under 0, 16 and 50 telemetry stream clients (``cli.bench_estop``;
``--only estop_latency_ms`` runs it alone, also with ``--quick``).
Numbers are wall-clock on whatever machine runs it (the batch trial also per CPU
second, and the live part says what else the machine ran); tests never assert them.
"""

from __future__ import annotations

import argparse
import gc
import json
import multiprocessing as mp
import os
import time
from typing import Any

import numpy as np

from haptwin.control.config import Condition, CouplingConfig, FixtureConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import WIDTH, field
from haptwin.control.ipc.ring import TelemetryReader, TelemetryRing
from haptwin.control.link.teleop import Teleoperation
from haptwin.runtime import dedicated_core
from haptwin.runtime.pacing import DEDICATED, SHARED
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.sim.operator import Status
from haptwin.sim.session import SimSession
from haptwin.sim.world import TwinWorld


def percentiles(samples_us: np.ndarray, keys: tuple[str, ...] = ("p50", "p99", "p999")) -> dict:
    """Named percentiles [µs] of ``samples_us``."""
    q = {"p50": 50, "p99": 99, "p999": 99.9, "max": 100}
    return {k: round(float(np.percentile(samples_us, q[k])), 2) for k in keys}


def tick_compute(condition: Condition, ticks: int) -> dict:
    """Both sides' ``Teleoperation.tick`` [µs] with the virtual channel active."""
    world = TwinWorld()
    config = CouplingConfig(condition=condition, fixture=FixtureConfig(distance=0.3))
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        config,
        world.timestep,
        world.config.scene.layout.obstacle_centres(),
    )
    durations = np.empty(ticks)
    wobble = np.array([0.3, -0.2, 0.2, 0.1, 0.1, -0.1, 0.05])
    clock = time.perf_counter
    gc.collect()
    gc.disable()  # as in the control process
    try:
        for k in range(ticks):
            master, slave = world.master.read(), world.slave.read()
            start = clock()
            out = teleop.tick(master, slave, world.time)
            durations[k] = clock() - start
            world.master.write(out.master.tau + wobble * np.sin(k / 300))
            world.slave.write(out.slave.tau)
            world.step()
    finally:
        gc.enable()
    return percentiles(durations[ticks // 10 :] * 1e6)


def _spin(n: int) -> float:
    acc = 0.0
    for i in range(n):
        acc += i * 0.5
    return acc


def constant_work(ticks: int, target_us: float) -> dict:
    """The timing of ``tick_compute`` around a workload of constant cost: a plain Python
    loop calibrated to take ``target_us`` [µs], with a world step between runs as there.
    Its spread (p99 over p50) is what this machine and the interleaved physics add to
    any tick of that length (interrupts, the hypervisor, caches), not what the control
    code varies by."""
    clock = time.perf_counter
    start = clock()
    _spin(100_000)
    n = max(1, round(100_000 * target_us * 1e-6 / (clock() - start)))
    world = TwinWorld()
    zero = np.zeros(7)
    durations = np.empty(ticks)
    gc.collect()
    gc.disable()
    try:
        for k in range(ticks):
            start = clock()
            _spin(n)
            durations[k] = clock() - start
            world.master.write(zero)
            world.slave.write(zero)
            world.step()
    finally:
        gc.enable()
    return percentiles(durations[ticks // 10 :] * 1e6)


def world_step(steps: int) -> dict:
    """One world step with both drivers [µs]."""
    world = TwinWorld()
    zero = np.zeros(7)
    durations = np.empty(steps)
    clock = time.perf_counter
    for i in range(steps):
        world.master.write(zero)
        world.slave.write(zero)
        start = clock()
        world.step()
        durations[i] = clock() - start
    return percentiles(durations * 1e6, ("p50", "p99"))


def batch_trial(max_seconds: float | None) -> dict:
    """A whole autopilot trial (torque, seed 0) in batch mode: per-tick cost and speed."""
    session = SimSession(coupling=CouplingConfig(condition=Condition.TORQUE), autopilot=True)
    limit = None if max_seconds is None else round(max_seconds / session.world.timestep)
    durations = []
    clock = time.perf_counter
    gc.collect()
    gc.disable()
    wall, cpu = clock(), time.process_time()
    try:
        while session.operator.status is Status.RUNNING and (
            limit is None or len(durations) < limit
        ):
            start = clock()
            session.tick()
            durations.append(clock() - start)
    finally:
        gc.enable()
    wall, cpu = clock() - wall, time.process_time() - cpu
    sim = len(durations) * session.world.timestep
    return {
        "tick_us": percentiles(np.array(durations) * 1e6, ("p50", "p99")),
        "realtime_factor": round(sim / wall, 2),
        # Per CPU second of this process: what the code achieves when other processes
        # take turns on the CPUs (the wall-clock figure above counts their time too).
        "cpu_realtime_factor": round(sim / cpu, 2) if cpu > 0 else None,
        "sim_s": round(sim, 3),
        "completed": session.operator.status is Status.COMPLETED,
    }


def rebuild(times: int) -> dict:
    """The lateness of the ticks around each StartTrial and Reset in a live control
    process (shared pacing), ``times`` of each: the rebuild runs in steps, one in each
    tick's slack after its row (``runtime.process.REBUILDS``), so a tick is late only
    if a step outlasts the slack. Per command: the largest lateness of the three ticks
    from the one whose row first shows it [µs], and how many were late (> 500 µs)."""
    out: dict[str, Any] = {}
    with ControlSupervisor(ProcessConfig(live=True, overrun="report")) as sup:
        reader = sup.reader()
        ticks: dict[str, list[int]] = {"start_trial": [], "reset": []}
        rows = []
        for k in range(times):
            for name, command in (
                ("start_trial", cmd.StartTrial(participant_seed=k % 3, autopilot=True)),
                ("reset", cmd.Reset()),
            ):
                ticks[name].append(int(sup.send(command).data["tick"]))
                time.sleep(0.3)  # the arms align, the operator lifts the peg
                rows.append(reader.poll())
        rows.append(reader.poll())
    table = np.concatenate(rows)
    lateness = dict(zip(field(table, "tick").astype(int), field(table, "lateness_us"), strict=True))
    for name, at in ticks.items():
        worst = np.array([max(lateness.get(t + d, 0.0) for d in range(3)) for t in at])
        out[f"{name}_lateness_us"] = percentiles(worst, ("p50", "max"))
        out[f"{name}_late"] = int(np.sum(worst > 500.0))
    out["times"] = times
    out["reader_lost_rows"] = int(reader.lost)
    return out


def telemetry_write(writes: int) -> dict:
    """One row into the ring [µs]."""
    ring = TelemetryRing.create(capacity=8192)
    row = np.arange(WIDTH, dtype=float)
    durations = np.empty(writes)
    clock = time.perf_counter
    try:
        for i in range(writes):
            start = clock()
            ring.write(row)
            durations[i] = clock() - start
    finally:
        ring.close()
    return percentiles(durations * 1e6, ("p50", "p99"))


def _fifo_cpu_ticks(exclude_pid: int | None) -> dict[int, int]:
    """CPU time [clock ticks] of every SCHED_FIFO/RR thread of other processes, by tid."""
    out: dict[int, int] = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        if int(pid) == exclude_pid:
            continue
        try:
            for tid in os.listdir(f"/proc/{pid}/task"):
                with open(f"/proc/{pid}/task/{tid}/stat") as f:
                    stat = f.read()
                fields = stat[stat.rindex(")") + 2 :].split()
                if int(fields[38]) in (1, 2):  # policy: SCHED_FIFO, SCHED_RR
                    out[int(tid)] = int(fields[11]) + int(fields[12])  # utime + stime
        except (OSError, IndexError, ValueError):
            continue
    return out


def _steal_ticks() -> int:
    """Clock ticks the hypervisor took from this machine's CPUs (``steal`` in /proc/stat)."""
    with open("/proc/stat") as f:
        fields = f.readline().split()
    return int(fields[8]) if len(fields) > 8 else 0


def _poll_at_60hz(ring_name: str, seconds: float, out) -> None:
    ring = TelemetryRing.attach(ring_name)
    reader = TelemetryReader(ring)
    lateness, missed = [], []
    end = time.monotonic() + seconds
    while True:
        rows = reader.poll()
        if len(rows):
            lateness.append(field(rows, "lateness_us"))
            missed.append(field(rows, "missed_ticks"))
        if time.monotonic() >= end:
            break
        time.sleep(1 / 60)
    missed_all = np.concatenate(missed)
    out.send((np.concatenate(lateness), float(missed_all[-1] - missed_all[0]), reader.lost))
    ring.close()


def live(seconds: float, pacing: str = SHARED) -> dict:
    """A live control process with the autopilot running trials, read at 60 Hz, paced
    ``pacing`` (``runtime.pacing``)."""
    ctx = mp.get_context("spawn")
    with ControlSupervisor(ProcessConfig(live=True, pacing=pacing)) as sup:
        # A start-up stall may have latched an overrun, which only a reset clears.
        sup.send(cmd.Reset())
        sup.send(cmd.StartTrial(participant_seed=0))
        recv, send = ctx.Pipe(duplex=False)
        reader = ctx.Process(target=_poll_at_60hz, args=(sup.ring.name, seconds, send), daemon=True)
        others, steal = _fifo_cpu_ticks(sup.info.get("pid")), _steal_ticks()
        reader.start()
        lateness, missed, lost = recv.recv()
        others_after, steal = _fifo_cpu_ticks(sup.info.get("pid")), _steal_ticks() - steal
        reader.join(5)
        status = sup.status()
    hz = os.sysconf("SC_CLK_TCK")
    other_fifo = sum(t - others.get(tid, 0) for tid, t in others_after.items())
    late = int(np.sum(lateness > 500.0))
    return {
        "pacing": pacing,
        "dedicated_core": sup.info.get("dedicated_core"),
        "seconds": seconds,
        "ticks": int(len(lateness)),
        "lateness_us": percentiles(lateness, ("p50", "p99", "max")),
        "late_ticks_per_100k": round(late / max(len(lateness), 1) * 1e5, 2),
        "missed_ticks": int(missed),  # deadlines skipped while the reader watched
        "reader_lost_rows": int(lost),
        "lateness_histogram": status["lateness_histogram"],
        "realtime_priority": status["realtime_priority"],
        "memory_locked": sup.info.get("memory_locked", False),
        # What else the machine ran meanwhile: SCHED_FIFO/RR threads of other processes
        # compete with the loop for the CPUs; steal is time the hypervisor took.
        "machine": {
            "other_fifo_cpu_s": round(other_fifo / hz, 2),
            "steal_s": round(steal / hz, 2),
            "cpus": os.cpu_count(),
        },
    }


def simulated_study(participants: int = 6, jobs: int = 2) -> dict:
    """Wall time [s] of ``haptwin study --simulated participants --jobs jobs`` (the
    paper's 3 trials per condition), written to a temporary folder, and its trials."""
    import tempfile
    from pathlib import Path

    from haptwin.cli.study import run_simulated_study

    with tempfile.TemporaryDirectory(prefix="haptwin-bench-study-") as folder:
        started = time.monotonic()
        result = run_simulated_study(participants, 0, Path(folder), jobs, progress=False)
        wall = time.monotonic() - started
    return {
        "wall_s": round(wall, 1),
        "participants": participants,
        "jobs": jobs,
        "completed_trials": result["completed_trials"],
        "aborted_trials": result["aborted_trials"],
        "trials_sim_s": result["trials_sim_s"],
    }


def ratios(result: dict[str, Any]) -> dict[str, float | None]:
    """The figures issue targets are stated in, as ratios within this run (absolute
    figures differ 2-3x between machines of one kind):

    - ``batch_tick_over_world_step``: a batch trial's tick p50 over the world step's p50;
    - ``torque_tick_over_world_step``: the torque tick's compute p50 over the same;
    - ``study_ideal_wall_s``: the study's simulated seconds over (jobs × this run's batch
      real-time factor), the wall time of a perfect speed-up on its jobs;
    - ``study_of_ideal``: that ideal over the study's wall time (1: ideal); ``None``
      without a study (``--quick``)."""
    world = result["world_step_us"]["p50"]
    out: dict[str, float | None] = {
        "batch_tick_over_world_step": round(result["batch_tick_us"]["p50"] / world, 3),
        "torque_tick_over_world_step": round(result["tick_compute_us"]["torque"]["p50"] / world, 3),
        "study_ideal_wall_s": None,
        "study_of_ideal": None,
    }
    study = result.get("study") or {}
    factor = result.get("batch_realtime_factor") or 0.0
    if "wall_s" in study and factor > 0 and study["wall_s"] > 0:
        ideal = study["trials_sim_s"] / (study["jobs"] * factor)
        out["study_ideal_wall_s"] = round(ideal, 1)
        out["study_of_ideal"] = round(ideal / study["wall_s"], 3)
    return out


def estop_figures(quick: bool) -> dict[str, Any]:
    """``estop_latency_ms`` (p50, p99, max per count of stream clients) and ``estop``,
    the rest of its run (``cli.bench_estop``)."""
    from haptwin.cli import bench_estop

    run = bench_estop.estop_latency(
        presses=bench_estop.QUICK_PRESSES if quick else bench_estop.PRESSES
    )
    return {"estop_latency_ms": run.pop("estop_latency_ms"), "estop": run}


#: Sections ``--only`` may run alone, and the function giving their figures.
SECTIONS = {"estop_latency_ms": estop_figures}


def run_bench(quick: bool, dedicated: bool = True, only: str | None = None) -> dict[str, Any]:
    """Every figure of ``haptwin bench``; ``dedicated=False`` skips the dedicated-core
    live run (which, as root, lifts the machine's real-time throttle while it runs);
    ``only``: just that section (``SECTIONS``)."""
    ticks = 5_000 if quick else 30_000
    result: dict[str, Any] = {"quick": quick}
    if only is not None:
        return result | SECTIONS[only](quick)
    result["tick_compute_us"] = {c.value: tick_compute(c, ticks) for c in Condition}
    result["constant_work_us"] = constant_work(ticks, result["tick_compute_us"]["torque"]["p50"])
    result["world_step_us"] = world_step(ticks)
    batch = batch_trial(5.0 if quick else None)
    result["batch_tick_us"] = batch["tick_us"]
    result["batch_realtime_factor"] = batch["realtime_factor"]
    result["batch_trial"] = {k: batch[k] for k in ("sim_s", "completed", "cpu_realtime_factor")}
    seconds = 10.0 if quick else 60.0
    result["live"] = live(seconds)
    refusal = dedicated_core.options().refusal() if dedicated else "skipped (--no-dedicated)"
    result["live_dedicated"] = {"refused": refusal} if refusal else live(seconds, DEDICATED)
    result["pacing_modes"] = {
        mode: {k: r.get(k) for k in ("late_ticks_per_100k", "refused")}
        | {"lateness_p99_us": r["lateness_us"]["p99"] if "lateness_us" in r else None}
        for mode, r in ((SHARED, result["live"]), (DEDICATED, result["live_dedicated"]))
    }
    result["telemetry_write_us"] = telemetry_write(20_000 if quick else 100_000)
    result["rebuild"] = rebuild(5 if quick else 30)
    # In the same run as the batch trial (issue 18); minutes, so not with --quick.
    result["study"] = {"skipped": "--quick"} if quick else simulated_study()
    # Its own console and minutes of presses: alone with --quick (``--only``).
    result |= {"estop_latency_ms": {"skipped": "--quick"}} if quick else estop_figures(quick)
    result["ratios"] = ratios(result)
    result["targets"] = {
        "ratios.batch_tick_over_world_step": 1.6,
        "ratios.torque_tick_over_world_step": 0.35,
        "ratios.study_of_ideal (at least)": 0.95,
        "tick_compute_us.torque.p99": 50.0,
        "batch_realtime_factor": 10.0,
        "study.wall_s": 120.0,
        "live.lateness_us.p99": 100.0,
        "live.late_ticks_per_100k": 10.0,
        "live_dedicated.late_ticks_per_100k": 10.0,
        "rebuild.start_trial_late": 0,
        "rebuild.reset_late": 0,
        "estop_latency_ms.50.p99": 100.0,
    }
    return result


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``haptwin bench``."""
    p = sub.add_parser("bench", help="measure the loop's cost and timing (prints JSON with --json)")
    p.add_argument("--quick", action="store_true", help="short runs, under a minute")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--no-dedicated",
        action="store_true",
        help="skip the dedicated-core live run (it takes a CPU and, as root, lifts the "
        "kernel's real-time throttle while it runs)",
    )
    p.add_argument(
        "--only",
        choices=sorted(SECTIONS),
        default=None,
        help="run only this section (estop_latency_ms: the e-stop's latency with 0, 16 "
        "and 50 telemetry stream clients, a console of its own, minutes)",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    result = run_bench(args.quick, dedicated=not args.no_dedicated, only=args.only)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0
