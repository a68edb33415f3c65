"""The task layout registered on the real table, kept in the data folder: ``haptwin up``
with the same ``--data`` starts on it (``task.registration``)."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from haptwin.errors import ConfigError
from haptwin.task.layout import TaskLayout
from haptwin.task.registration import POINTS, points_of, with_points

FILE_NAME = "layout.json"
#: The file's list of the parts registered on the table (``registered_points``).
REGISTERED_KEY = "points_registered"
log = logging.getLogger(__name__)


def load(folder: Path | None, layout: TaskLayout) -> TaskLayout:
    """``layout`` with the points registered in ``folder`` put in; ``layout`` itself when
    nothing was registered there, or when what was is unreadable or refused (logged)."""
    path = Path(folder) / FILE_NAME if folder is not None else None
    if path is None or not path.is_file():
        return layout
    try:
        return with_points(layout, json.loads(path.read_text()))
    except (OSError, ValueError, ConfigError) as exc:
        log.warning("ignoring the registered layout in %s: %s", path, exc)
        return layout


def registered_points(folder: Path | None) -> tuple[str, ...]:
    """The parts of the task (``registration.POINTS``) registered on the table in
    ``folder``'s layout file, in order; none without a readable one. A real lab descends
    into its start hole only once ``"start_hole"`` is among them (``LabConfig.registered``)."""
    path = Path(folder) / FILE_NAME if folder is not None else None
    if path is None or not path.is_file():
        return ()
    try:
        named = json.loads(path.read_text()).get(REGISTERED_KEY, [])
    except (OSError, ValueError, AttributeError):
        return ()
    return tuple(p for p in POINTS if isinstance(named, list) and p in named)


def save(folder: Path, layout: TaskLayout, point: str | None = None) -> Path:
    """Write ``layout``'s registered points to ``folder`` atomically, with the names of
    the parts registered so far (those already in the file, and ``point``)."""
    path = Path(folder) / FILE_NAME
    done = set(registered_points(folder)) | ({point} if point else set())
    body = {**points_of(layout), REGISTERED_KEY: [p for p in POINTS if p in done]}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(body, indent=1))
    os.replace(tmp, path)
    return path
