"""The recorded study a command reads (``haptwin analyze``, ``haptwin calibrate``): its
folder or database, which of its studies, where the output goes, text or JSON."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from haptwin.errors import ConfigError
from haptwin.study.db import Database, resolve
from haptwin.study.service import StudyService


def add_source_arguments(p: argparse.ArgumentParser, out_help: str, json_help: str) -> None:
    """The arguments every command on a recorded study takes."""
    p.add_argument("source", type=Path, help="study folder or its SQLite database")
    p.add_argument("--study", default=None, help="study name or id (default: the newest)")
    p.add_argument("--out", type=Path, default=None, help=out_help)
    p.add_argument("--json", action="store_true", help=json_help)


def pick_study(service: StudyService, name: str | None) -> dict:
    """The study named ``name``, or the only (else the newest) one."""
    studies = service.studies()
    if not studies:
        raise ConfigError("study", "the database holds no study")
    if name is None:
        return max(studies, key=lambda s: s["created_at"])
    for s in studies:
        if s["name"] == name or str(s["id"]) == name:
            return s
    raise ConfigError("study", f"no study {name!r}; there are {[s['name'] for s in studies]}")


@contextmanager
def open_study(source: Path, name: str | None) -> Iterator[tuple[Path, StudyService, dict]]:
    """The database's path, its service and the study chosen (``pick_study``), the
    database open (never created) until the block ends."""
    path = resolve(source)
    db = Database(path, create=False)
    try:
        service = StudyService(db)
        yield path, service, pick_study(service, name)
    finally:
        db.close()
