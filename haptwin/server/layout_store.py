"""The task layout registered on the real table, kept in the data folder: ``haptwin up``
with the same ``--data`` starts on it (``task.registration``)."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from haptwin.errors import ConfigError
from haptwin.task.layout import TaskLayout
from haptwin.task.registration import points_of, with_points

FILE_NAME = "layout.json"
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


def save(folder: Path, layout: TaskLayout) -> Path:
    """Write ``layout``'s registered points to ``folder`` atomically."""
    path = Path(folder) / FILE_NAME
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(points_of(layout), indent=1))
    os.replace(tmp, path)
    return path
