"""``haptwin calibrate STUDY_DIR_OR_DB``: a study's variance components, as a population file.

Fits the mixed model of ``study.population`` to each measure of the study's completed
trials (a lab's pilot study with real people, recorded by haptwin) and writes the
components to a population file (default ``<study>/population.json``), which
``haptwin power --population FILE`` plans with.
"""

from __future__ import annotations

import argparse

from haptwin.cli.study_source import add_source_arguments, open_study
from haptwin.serialize import print_json


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``haptwin calibrate``."""
    p = sub.add_parser(
        "calibrate", help="fit a pilot study's variance components into a population file"
    )
    add_source_arguments(
        p,
        "population file (default: <study>/population.json)",
        "print the population as one JSON object",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from haptwin.study.analysis.dataset import load  # pandas and pingouin: slow to import
    from haptwin.study.population import population, write_population

    with open_study(args.source, args.study) as (path, service, study):
        data = load(service, study["id"])
    content = population(data.trials, f"{path} (study {study['name']})")
    out = write_population(content, args.out or path.parent / "population.json")
    if args.json:
        print_json({**content, "file": str(out)})
        return 0
    print(f"study {study['name']}: population file {out}")
    for name, m in content["measures"].items():
        sd = m["log_sd"]
        print(
            f"  {name:<16} between people {sd['person']:.3f}, person × condition "
            f"{sd['person_condition']:.3f}, trial to trial {sd['residual']:.3f} (log SD); "
            f"practice {100 * m['practice_per_trial']:+.1f} %/trial; "
            f"{m['participants']} people, {m['trials']} trials"
        )
    for name, why in content["skipped"].items():
        print(f"  {name:<16} not calibrated: {why}")
    return 0
