"""Closing a recorded trial: Parquet with its metadata, a Rerun recording, its measures.

The chunked stream is copied to ``log.parquet`` batch by batch, one row group of
``ROW_GROUP_ROWS`` at a time (a torn last chunk is dropped), so a long trial is never
held in memory whole; only the columns the measures
and the ``.rrd`` need are kept while copying. The Parquet file carries the trial's
annotation (config, study ids), outcome and the software version in its metadata, is
renamed into place once complete, and only then is the stream removed. A failure keeps
the stream and says why.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from haptwin.control.ipc.layout import FIELDS
from haptwin.serialize import to_jsonable
from haptwin.study.measures import trial_measures
from haptwin.study.recording.chunk_log import META_KEY, StreamBatches
from haptwin.study.recording.rrd import write_rrd
from haptwin.study.trial_log import PARQUET_OPTIONS

#: Rows per Parquet row group: the most the copy holds in memory at once (about 20 MB;
#: the stream's own batches are one recorder poll, ~50 rows, too small for Parquet).
ROW_GROUP_ROWS = 16384
#: Row fields the measures (eqs. 5–7, time, contact force) and the ``.rrd`` read.
KEPT_FIELDS = frozenset(
    {
        "t",
        "fine",
        "trial_state",
        "contact_force",
        "q_m",
        "dq_m",
        "q_s",
        "x_s",
        "puck",
        "tau_ext_m",
        "tau_ext_s",
        "tau_cmd_m",
        "tau_h",
        "segment",
        "w_virtual",
        "condition",
        "f_fixture",
        "tau_ext_true_m",
        "tau_ext_true_s",
        "tau_ext_ideal_m",
        "tau_ext_ideal_s",
    }
)


@dataclass
class FinishedTrial:
    """A trial the recorder closed.

    Attributes:
        trial_id: the control process's trial id.
        status: ``"completed"`` or ``"aborted"``.
        reason: why it ended (``"completed"``, the experimenter's reason, a fault…).
        folder: where its files are; ``files`` names them by kind (parquet, rrd, stream).
        rows: ticks recorded; ``lost``: rows the reader missed (a fault when > 0).
        measures: the paper's measures, or ``None`` when the log could not be read.
        annotation: what the starter attached (config, study ids).
        error: what went wrong while recording or finalising, else ``""``.
        ran: whether its clock ran (a running tick was recorded); ``None``: not known
            (judged from its measures).
        files_status: ``"pending"`` until finalised, then ``"ready"`` or ``"failed"``
            (``lifecycle.FilesStatus``).
    """

    trial_id: int
    status: str
    reason: str
    folder: Path
    rows: int
    lost: int
    started_at: float
    ended_at: float
    files: dict[str, str] = field(default_factory=dict)
    measures: dict[str, Any] | None = None
    annotation: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    ran: bool | None = None
    files_status: str = "pending"


def _kept_columns() -> list[str]:
    names = []
    for name, width in FIELDS:
        if name in KEPT_FIELDS:
            names += [name] if width == 1 else [f"{name}_{i}" for i in range(width)]
    return names


def finalize_trial(finished: FinishedTrial, dt: float, replay: bool = True) -> None:
    """Fill ``finished.files`` and ``finished.measures``; raise on a failure (the stream
    stays). ``replay``: also write the Rerun recording."""
    stream_path = Path(finished.files["stream"])
    stream = StreamBatches(stream_path)
    parquet = stream_path.with_suffix(".parquet")
    tmp = stream_path.with_suffix(".parquet.partial")
    kept_names = [n for n in _kept_columns() if n in stream.schema.names]
    kept: list[pa.RecordBatch] = []
    writer = pq.ParquetWriter(
        tmp, stream.schema.remove_metadata(), store_schema=False, **PARQUET_OPTIONS
    )
    try:
        group: list[pa.RecordBatch] = []
        for batch in stream:
            group.append(batch)
            kept.append(batch.select(kept_names))
            if sum(b.num_rows for b in group) >= ROW_GROUP_ROWS:
                writer.write_table(pa.Table.from_batches(group))
                group = []
        if group:
            writer.write_table(pa.Table.from_batches(group))
        finished.rows = sum(b.num_rows for b in kept)  # what the Parquet file holds
        if not finished.rows:
            finished.measures = None
            writer.close()
            tmp.unlink()
            return
        table = pa.Table.from_batches(
            kept, schema=pa.schema([stream.schema.field(n) for n in kept_names])
        )
        columns = {n: table.column(n).to_numpy() for n in kept_names}
        finished.measures = to_jsonable(trial_measures(columns, dt))
        meta = {
            **stream.meta,
            "trial_id": finished.trial_id,
            "status": finished.status,
            "reason": finished.reason,
            "rows": finished.rows,
            "lost_rows": finished.lost,
            "measures": finished.measures,
            "annotation": to_jsonable(finished.annotation),
            "error": finished.error,
        }
        writer.add_key_value_metadata({META_KEY: json.dumps(meta).encode()})
        writer.close()
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(parquet)
    finished.files["parquet"] = str(parquet)
    stream_path.unlink()
    del finished.files["stream"]
    if not replay:
        return
    rrd = write_rrd(columns, stream_path.with_name("replay.rrd"), f"trial-{finished.trial_id}")
    finished.files["rrd"] = str(rrd)
