"""``haptwin power``: how many participants a study needs.

With ``--population FILE`` (``haptwin calibrate`` on a lab's pilot study) and
``--effect D``: the power of the mixed model (``study.population.mixed_power``) to find
a condition whose measure differs by the relative amount D from the others, per
sample size, from the pilot's own variance components. This is the estimate to plan
with.

Without it, a rehearsal of the pipeline: ``--participants 4,6,8,12 --replicates R``
runs R simulated studies per sample size (``haptwin study --simulated N`` each, on
``--backend local`` or ``ray``), then per sample size, measure and effect (condition,
manipulation type) the share of studies whose two-way ANOVA finds the effect at
α = 0.05, and a figure of power against participants (``study.power``). Simulated
people are not a lab's people (docs: how far to trust the simulated study), so the
output says it is a rehearsal, not a power estimate. Each replicate is recorded as it
ends: the same command on the same ``--out`` resumes a killed run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from haptwin.cli.study import add_run_arguments, run_simulated_study
from haptwin.errors import ConfigError
from haptwin.serialize import print_json, to_jsonable
from haptwin.study.backends import check_backend
from haptwin.study.population import ALPHA as MIXED_ALPHA
from haptwin.study.population import MEASURE_COLUMNS, mixed_power, read_population
from haptwin.study.power import ALPHA, EFFECTS, power_figure, run_power

DEFAULT_OUT = Path("data") / "power"


def sample_sizes(text: str) -> list[int]:
    """``"4,6,8"`` → ``[4, 6, 8]``; ``ConfigError`` for anything else."""
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ConfigError("participants", f"{text!r} is not a list like 4,6,8,12") from None
    if not sizes or len(set(sizes)) != len(sizes):
        raise ConfigError("participants", f"{text!r}: give distinct sample sizes like 4,6,8,12")
    return sorted(sizes)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``haptwin power``."""
    p = sub.add_parser("power", help="power of a planned study against its participant count")
    p.add_argument("--participants", required=True, help="sample sizes to simulate, e.g. 4,6,8,12")
    p.add_argument("--replicates", type=int, required=True, help="simulated studies per size")
    p.add_argument("--seed", type=int, default=0, help="seed of the whole run")
    p.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help="run folder; the same folder resumes"
    )
    p.add_argument(
        "--population",
        type=Path,
        default=None,
        help="population file of a pilot study (haptwin calibrate): mixed-model power",
    )
    p.add_argument(
        "--effect",
        type=float,
        default=None,
        help="with --population: the smallest effect of interest, a relative change of the "
        "measure in one condition (0.1: 10 %% longer)",
    )
    p.add_argument(
        "--measure",
        choices=sorted(MEASURE_COLUMNS),
        default="completion_time",
        help="with --population: the measure to plan for",
    )
    add_run_arguments(p, 2, "parallel trials (local backend)")
    p.set_defaults(func=main)


#: What a power run without a population file is.
REHEARSAL = (
    "rehearsal of the pipeline on simulated participants, not a power estimate: "
    "calibrate on a pilot study (haptwin calibrate) and pass --population and --effect"
)


def mixed_main(args: argparse.Namespace, sizes: list[int]) -> int:
    """``--population``: mixed-model power from the pilot's variance components."""
    if args.effect is None:
        raise ConfigError("effect", "--population needs --effect, the smallest effect of interest")
    content = read_population(args.population)
    components = content["measures"].get(args.measure)
    if components is None:
        raise ConfigError(
            "measure", f"{args.population} holds no {args.measure!r}: {sorted(content['measures'])}"
        )
    bar = tqdm(
        total=len(sizes) * args.replicates,
        desc="mixed-model fits",
        unit="study",
        disable=args.json and not sys.stderr.isatty(),
        file=sys.stderr,
    )
    power = mixed_power(
        components,
        sizes,
        args.effect,
        args.replicates,
        trials_per_condition=args.trials,
        seed=args.seed,
        progress=lambda: bar.update(1),
    )
    bar.close()
    result = {
        "mode": "mixed model",
        "rehearsal": False,
        "population": str(args.population),
        "source": content.get("source"),
        "measure": args.measure,
        "effect": args.effect,
        "trials_per_condition": args.trials,
        "alpha": MIXED_ALPHA,
        "components": components["log_sd"],
        "power": power,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "power.json").write_text(json.dumps(to_jsonable(result), indent=2))
    if args.json:
        print_json(result)
        return 0
    print(
        f"mixed-model power at α = {MIXED_ALPHA} for {args.measure} {100 * args.effect:+g} % "
        f"in one condition, {args.trials} trials per condition, from {args.population}:"
    )
    for n, cell in power.items():
        print(
            f"  N={n:>3} power {cell['power']:.2f} ({cell['found']}/{cell['replicates']} "
            f"studies, {cell['fitted']} fitted)"
        )
    return 0


def main(args: argparse.Namespace) -> int:
    sizes = sample_sizes(args.participants)
    if args.population is not None:
        return mixed_main(args, sizes)
    if args.effect is not None:
        raise ConfigError("effect", "--effect needs --population (haptwin calibrate)")
    if args.jobs < 1:
        raise ConfigError("jobs", "must be at least 1")
    if args.seed < 0:
        raise ConfigError("seed", "must be a non-negative integer")
    check_backend(args.backend, args.address)
    progress = not args.json or sys.stderr.isatty()
    bar = tqdm(
        total=len(sizes) * args.replicates,
        desc="simulated studies",
        unit="study",
        disable=not progress,
        file=sys.stderr,
    )

    def one_study(n: int, seed: int, where: Path) -> dict[str, Any]:
        return run_simulated_study(
            n,
            seed,
            where,
            args.jobs,
            args.trials,
            args.max_time,
            progress=False,
            backend=args.backend,
            address=args.address,
        )

    def step(row: dict[str, Any]) -> None:
        bar.set_postfix_str(f"N={row['participants']} r={row['replicate']}")
        bar.update(1)

    result = run_power(
        sizes,
        args.replicates,
        args.out,
        one_study,
        seed=args.seed,
        settings={"trials": args.trials, "max_time": args.max_time},
        on_replicate=step,
    )
    bar.close()
    result["figure"] = str(power_figure(result["power"], args.out / "power.png"))
    result["rehearsal"], result["note"] = True, REHEARSAL
    (args.out / "power.json").write_text(json.dumps(to_jsonable(result), indent=2))
    if args.json:
        print_json(result)
        return 0
    print(f"{REHEARSAL}.")
    print(
        f"power at α = {ALPHA}: {result['ran']} studies run, {result['resumed']} resumed "
        f"from {args.out}"
    )
    for n, measures in result["power"].items():
        for m, effects in measures.items():
            cells = ", ".join(
                f"{e} {effects[e]['power']:.2f} ({effects[e]['tested']}/"
                f"{effects[e]['replicates']} tested)"
                for e in EFFECTS
            )
            print(f"  N={n:>3} {m:<16} {cells}")
    print(f"  figure: {result['figure']}")
    return 0
