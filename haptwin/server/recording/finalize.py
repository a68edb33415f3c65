"""Closing a recorded trial: Parquet with its metadata, a Rerun recording, its measures.

The chunked stream is read back (a torn last chunk is dropped), written to
``log.parquet`` with the trial's annotation (config, study ids), outcome and the
software version in the metadata, and removed once the Parquet file is complete. The
``.rrd`` is written from the same columns. A failure keeps the stream and says why.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from haptwin.control.ipc.layout import column_names
from haptwin.server.measures import trial_measures
from haptwin.server.recording.chunk_log import read_stream
from haptwin.server.recording.rrd import write_rrd
from haptwin.server.serialize import to_jsonable
from haptwin.server.trial_log import write_table

if TYPE_CHECKING:
    from haptwin.server.recording.recorder import FinishedTrial


def finalize_trial(finished: FinishedTrial, dt: float) -> None:
    """Fill ``finished.files`` and ``finished.measures``; raise on a failure (the stream
    stays)."""
    stream = Path(finished.files["stream"])
    columns, stream_meta, _ = read_stream(stream)
    if not columns or len(next(iter(columns.values()))) == 0:
        finished.measures = None
        return
    finished.measures = to_jsonable(trial_measures(columns, dt))
    meta = {
        **stream_meta,
        "trial_id": finished.trial_id,
        "status": finished.status,
        "reason": finished.reason,
        "rows": finished.rows,
        "lost_rows": finished.lost,
        "measures": finished.measures,
        "annotation": to_jsonable(finished.annotation),
        "error": finished.error,
    }
    table = np.column_stack([columns[name] for name in column_names()])
    parquet = write_table(table, stream.with_suffix(".parquet"), meta)
    finished.files["parquet"] = str(parquet)
    stream.unlink()
    del finished.files["stream"]
    rrd = write_rrd(columns, stream.with_name("replay.rrd"), f"trial-{finished.trial_id}")
    finished.files["rrd"] = str(rrd)
