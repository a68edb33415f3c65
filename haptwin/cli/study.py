"""``haptwin study --simulated N``: rehearse a whole study with simulated participants.

N simulated participants (distinct seeded parameters) × the three conditions × the
trials per condition, each participant in the Latin-square order the study database
assigns, run in parallel across ``--jobs`` processes or on Ray (``--backend ray``,
``--address``: ``study.backends``; headless, simulated time), each
trial's log finalised to Parquet with a Rerun recording beside it; then the simulated
TLX, then the analysis and its report.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from haptwin.control.config import Condition, CouplingConfig
from haptwin.errors import ConfigError
from haptwin.runtime.config_file import Settings, add_config_option, load_settings
from haptwin.serialize import print_json, to_jsonable
from haptwin.sim.participant import Spread
from haptwin.sim.world import SimConfig
from haptwin.study.backends import BACKENDS, check_backend, run_all
from haptwin.study.db import Database
from haptwin.study.measures import trial_measures
from haptwin.study.service import StudyService
from haptwin.study.simulated_tlx import simulated_tlx
from haptwin.study.trial_log import write_log
from haptwin.task.plan import Direction

DEFAULT_OUT = Path("data") / "studies"


@dataclasses.dataclass(frozen=True)
class Job:
    """One study trial for a worker process."""

    trial_id: int
    participant: str
    condition: str
    repetition: int
    world_seed: int
    participant_seed: int
    max_time: float
    folder: str
    direction: str = "forward"
    session_trial: int = 1
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    coupling: CouplingConfig = dataclasses.field(default_factory=CouplingConfig)
    spread: Spread = dataclasses.field(default_factory=Spread)
    visibility: str = "direct"


def participant_seed(study_seed: int, k: int) -> int:
    """The simulated participant of the ``k``-th participant of a study (distinct per k)."""
    return study_seed * 1000 + k + 1


def world_seed(study_seed: int, k: int, position: int) -> int:
    """Sensor noise and bias of one trial: its own stream per participant and slot."""
    return int(np.random.SeedSequence([study_seed, k, position]).generate_state(1)[0] >> 1)


def run_job(job: Job) -> dict[str, Any]:
    """Run one trial (in a worker process) and write its files; returns what the
    database needs."""
    from haptwin.sim.headless_trial import TrialSpec, run_trial
    from haptwin.study.recording.rrd import write_rrd

    spec = TrialSpec(
        condition=Condition.parse(job.condition),
        seed=job.world_seed,
        participant_seed=job.participant_seed,
        max_time=job.max_time,
        direction=job.direction,
        sim=job.sim,
        coupling=job.coupling,
        trial_id=job.trial_id,  # the database's id, in every telemetry row
        session_trial=job.session_trial,
        spread=job.spread,
        visibility=job.visibility,
    )
    outcome, record = run_trial(spec)
    columns = record.columns()
    measures = to_jsonable(trial_measures(columns, spec.sim.scene.timestep))
    measures["arm_errors"] = outcome.arm_errors  # the simulated lab's robots, e(q)
    folder = Path(job.folder)
    meta = {
        "trial_id": job.trial_id,
        "study_trial_id": job.trial_id,
        "participant": job.participant,
        "condition": job.condition,
        "repetition": job.repetition,
        "direction": job.direction,
        "visibility": job.visibility,
        "config": to_jsonable({"spec": spec, "coupling_run": outcome.coupling}),
        "outcome": to_jsonable(
            {"completed": outcome.completed, "reason": outcome.reason, "measures": measures}
        ),
    }
    parquet = write_log(record, folder / "log.parquet", meta)
    rrd = write_rrd(columns, folder / "replay.rrd", f"study-trial-{job.trial_id}")
    return {
        "trial_id": job.trial_id,
        "completed": outcome.completed,
        "reason": outcome.reason or ("completed" if outcome.completed else "not completed"),
        "ran": outcome.milestones.get("left_start_hole") is not None,
        "measures": measures,
        "files": {"parquet": str(parquet), "rrd": str(rrd)},
        "wall_s": outcome.wall_s,
        "sim_s": outcome.sim_s,
    }


def run_simulated_study(
    participants: int,
    seed: int,
    out: Path,
    jobs: int,
    trials_per_condition: int = 3,
    max_time: float = 90.0,
    progress: bool = True,
    settings: Settings | None = None,
    backend: str = "local",
    address: str | None = None,
    spread: Spread | None = None,
    screen: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Create, run and analyse a simulated study in ``out``; returns the analysis. Every
    trial runs the layout and coupling of ``settings`` (its condition from the design),
    on ``backend`` (``study.backends``: ``jobs`` local processes, or Ray, on the cluster
    at ``address`` if given), with simulated people of ``spread`` (default: the cited
    one); the trials of the conditions in ``screen`` are watched on the participant
    screen (``sim.screen_view``), the others directly."""
    screen = tuple(Condition.parse(c).value for c in screen)
    spread = spread or Spread()
    settings = settings or Settings()
    if participants < 2:
        raise ConfigError("participants", "a study needs at least 2 participants for the tests")
    check_backend(backend, address)
    out.mkdir(parents=True, exist_ok=True)
    db = Database(out)
    service = StudyService(db)
    name = f"simulated-{participants}p-seed{seed}-{dt.datetime.now():%Y%m%d-%H%M%S}"
    study = service.create_study(
        name, seed=seed, trials_per_condition=trials_per_condition, simulated=True
    )
    work: list[Job] = []
    people = []
    # one simulated lab: its two robots' e(q) the same in every trial of the study
    sim = dataclasses.replace(settings.sim, lab_seed=seed)
    for k in range(participants):
        p_seed = participant_seed(seed, k)
        person = service.add_participant(study["id"], f"S{k + 1:02d}", simulated_seed=p_seed)
        people.append(person)
        for t in service.trials(study["id"], person["id"]):
            folder = (
                out
                / "trials"
                / (f"{person['code']}-{t['position']:02d}-{t['condition']}-r{t['repetition']}")
            )
            work.append(
                Job(
                    t["id"],
                    person["code"],
                    t["condition"],
                    t["repetition"],
                    world_seed(seed, k, t["position"]),
                    p_seed,
                    max_time,
                    str(folder),
                    Direction.of_trial(t["repetition"] - 1).value,
                    t["position"] + 1,
                    sim,
                    settings.coupling,
                    spread,
                    "screen" if t["condition"] in screen else "direct",
                )
            )
    started = time.monotonic()
    bar = tqdm(
        total=len(work),
        desc="simulated trials",
        unit="trial",
        disable=not progress,
        file=sys.stderr,
    )
    for job in work:
        service.transition(job.trial_id, "armed", started_at=time.time())
    sim_s = 0.0  # simulated seconds of all trials (haptwin bench's ideal speed-up)
    for job, r, error in run_all(run_job, work, jobs, backend, address):
        if error is None:
            sim_s += r["sim_s"]
            service.finish(
                job.trial_id,
                "completed" if r["completed"] else "aborted",
                r["reason"],
                ran=r["ran"],
                measures=r["measures"],
                files=r["files"],
                files_status="ready" if r["files"] else "",
            )
        else:  # a crashed trial is kept, with why
            service.finish(job.trial_id, "aborted", f"the trial crashed: {error}", ran=False)
        bar.update(1)
    bar.close()
    for person in people:
        trials = service.trials(study["id"], person["id"])
        due = service.tlx_due(person["id"])  # a block with an aborted trial has no TLX
        for condition in person["condition_order"]:
            if condition not in due:
                continue
            block = [t for t in trials if t["condition"] == condition]
            scores = simulated_tlx(person["simulated_seed"], condition, block)
            service.submit_tlx(person["id"], condition, scores, simulated=True)
    from haptwin.study.analysis.report import write_report  # pingouin: slow to import

    result = write_report(service, study["id"], out / "report")
    result["wall_s"] = round(time.monotonic() - started, 1)
    result["database"] = str(db.path)
    result["spread"] = dataclasses.asdict(spread)  # the simulated people's
    result["trials_sim_s"] = round(sim_s, 3)
    db.close()
    return result


def json_summary(result: dict[str, Any]) -> dict[str, Any]:
    """The one object ``--json`` prints: per measure the ANOVA's F and p for condition,
    manipulation type and interaction, and the per-condition means."""
    measures = {}
    for key, entry in result["measures"].items():
        anova = entry.get("anova") or {}
        measures[key] = {
            **{
                effect: {
                    "F": (anova.get(effect) or {}).get("F"),
                    "p": (anova.get(effect) or {}).get("p"),
                }
                for effect in ("condition", "manipulation", "interaction")
            },
            "means": entry["condition_means"],
        }
    return {
        "study": result["study"],
        "participants": result["participants"],
        "completed_trials": result["completed_trials"],
        "aborted_trials": result["aborted_trials"],
        "measures": measures,
        "variance": result.get("variance"),
        "spread": result.get("spread"),
        "trials_sim_s": result.get("trials_sim_s"),
        "tlx": {
            "means": {c: v["mean"] for c, v in result["tlx"]["means"].items()},
            "friedman": result["tlx"].get("friedman"),
            "placeholder": result["tlx"].get("placeholder", False),
        },
        "report": result["files"]["report"],
        "database": result["database"],
        "wall_s": result["wall_s"],
    }


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``haptwin study``."""
    p = sub.add_parser("study", help="run a whole study with simulated participants, analysed")
    p.add_argument(
        "--simulated", type=int, required=True, metavar="N", help="number of simulated participants"
    )
    add_config_option(
        p,
        "Every trial runs its layout, obstacles and coupling (weights, fixture, gains); each "
        "trial's condition comes from the study's design, and the file's seed is the study "
        "seed unless --seed is given. Trials run on the simulation.",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="study seed: orders, participants, each trial's world (default: the config "
        "file's seed, else 0)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="study folder (default data/studies/simulated-<time>)",
    )
    p.add_argument(
        "--population",
        type=Path,
        default=None,
        help="population file of a pilot study (haptwin calibrate): the simulated people "
        "spread as its completion time does (between people, trial to trial)",
    )
    p.add_argument(
        "--screen",
        default="",
        metavar="CONDITIONS",
        help="conditions (comma-separated: none,position,torque) whose trials the "
        "participant watches on the participant screen instead of directly (the "
        "study's visibility per condition)",
    )
    add_run_arguments(p, os.cpu_count() or 1, "parallel trials")
    p.set_defaults(func=main)


def add_run_arguments(p: argparse.ArgumentParser, jobs: int, jobs_help: str) -> None:
    """How simulated trials run, shared with ``haptwin power``: ``--jobs`` (default
    ``jobs``), ``--trials``, ``--max-time``, ``--json``, ``--backend`` and ``--address``
    (``study.backends``)."""
    p.add_argument("--jobs", type=int, default=jobs, help=jobs_help)
    p.add_argument("--trials", type=int, default=3, help="trials per condition")
    p.add_argument(
        "--max-time", type=float, default=90.0, help="simulated time limit per trial [s]"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="where the trials run: local processes (--jobs) or Ray (pip install -e '.[cluster]')",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to run on (auto, or ray://HOST:10001); default: a local Ray, --jobs CPUs",
    )


def main(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise ConfigError("jobs", "must be at least 1")
    settings = load_settings(args.config)
    seed = settings.sim.seed if args.seed is None else args.seed
    if seed < 0:
        raise ConfigError("seed", "must be a non-negative integer")
    spread = None
    if args.population is not None:
        from haptwin.study.population import read_population

        spread = Spread.from_population(read_population(args.population))
    out = args.out or DEFAULT_OUT / f"simulated-{dt.datetime.now():%Y%m%d-%H%M%S}"
    result = run_simulated_study(
        args.simulated,
        seed,
        out,
        args.jobs,
        args.trials,
        args.max_time,
        progress=not args.json or sys.stderr.isatty(),
        settings=settings,
        backend=args.backend,
        address=args.address,
        spread=spread,
        screen=tuple(c.strip() for c in args.screen.split(",") if c.strip()),
    )
    summary = json_summary(result)
    if args.json:
        print_json(summary)
    else:
        print(
            f"study {summary['study']}: {summary['completed_trials']} completed, "
            f"{summary['aborted_trials']} aborted trials in {summary['wall_s']} s"
        )
        for key, m in summary["measures"].items():
            c = m["condition"]
            f = f"F = {c['F']:.2f}, p = {c['p']:.3g}" if c["F"] is not None else "no test"
            means = ", ".join(f"{k} {v:.3f}" for k, v in m["means"].items() if v is not None)
            print(f"  {key:<16} condition {f}; means {means}")
        print(f"  report: {summary['report']}")
    return 0
