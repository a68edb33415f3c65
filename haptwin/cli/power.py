"""``haptwin power``: how many participants a study needs, by simulating it many times.

``--participants 4,6,8,12 --replicates R``: R simulated studies per sample size
(``haptwin study --simulated N`` each, on ``--backend local`` or ``ray``), then per
sample size, measure and effect (condition, manipulation type) the share of studies
whose two-way ANOVA finds the effect at α = 0.05, and a figure of power against
participants (``study.power``). Each replicate is recorded as it ends: the same
command on the same ``--out`` resumes a killed run.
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
from haptwin.serialize import to_jsonable
from haptwin.study.backends import check_backend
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
    add_run_arguments(p, 2, "parallel trials (local backend)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    sizes = sample_sizes(args.participants)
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
    (args.out / "power.json").write_text(json.dumps(to_jsonable(result), indent=2))
    if args.json:
        print(json.dumps(to_jsonable(result)))
        return 0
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
