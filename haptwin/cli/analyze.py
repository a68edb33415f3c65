"""``haptwin analyze STUDY_DIR_OR_DB``: the paper's analysis of a study, as a report."""

from __future__ import annotations

import argparse

from haptwin.cli.study_source import add_source_arguments, open_study
from haptwin.serialize import print_json


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``haptwin analyze``."""
    p = sub.add_parser("analyze", help="analyse a study: ANOVA, post-hoc tests, figures, report")
    add_source_arguments(
        p, "report folder (default: <study>/report)", "print the analysis as one JSON object"
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from haptwin.study.analysis.report import write_report  # pingouin: slow to import

    with open_study(args.source, args.study) as (path, service, study):
        result = write_report(service, study["id"], args.out or path.parent / "report")
    if args.json:
        print_json(result)
    else:
        print(
            f"study {result['study']}: {result['completed_trials']} completed trials; "
            f"report at {result['files']['report']}"
        )
    return 0
