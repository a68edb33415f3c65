"""A trial's per-tick log on disk: one Parquet file with the config in its metadata."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from haptwin import __version__
from haptwin.errors import HaptwinError
from haptwin.sim.trial_record import TrialRecord, column_names
from haptwin.study.recording.chunk_log import (
    STREAM_SUFFIX,
    RecordingError,
    columns_schema,
    read_stream,
)

META_KEY = b"haptwin"


class LogError(HaptwinError):
    """A trial log is missing or unreadable."""


#: How every trial log is stored: float64 samples byte-stream-split (their bytes grouped
#: by significance) before zstd, no dictionary. For a 10 s trial (236 columns) that wrote
#: in 0.04 s instead of 0.27 s, to 9.9 MB instead of 14.3 MB, and read back 10× faster.
PARQUET_OPTIONS: dict[str, Any] = {
    "compression": "zstd",
    "use_dictionary": False,
    "column_encoding": "BYTE_STREAM_SPLIT",
}
#: Rows per row group of a trial log written from memory.
ROW_GROUP_ROWS = 4096


def write_log(record: TrialRecord, path: Path, meta: dict[str, Any]) -> Path:
    """Write every tick losslessly (float64) to ``path``; ``meta`` (config, outcome) rides
    along as JSON in the file's schema metadata."""
    return write_blocks(record.blocks(), path, meta)


def write_table(table: np.ndarray, path: Path, meta: dict[str, Any]) -> Path:
    """Write rows (n, WIDTH) in the telemetry layout to Parquet at ``path``, atomically."""
    return write_blocks([np.asarray(table, dtype=np.float64)], path, meta)


def write_blocks(blocks: Iterable[np.ndarray], path: Path, meta: dict[str, Any]) -> Path:
    """Write row blocks (each (n, WIDTH), in order) to Parquet at ``path``, atomically.

    Each row group is transposed into one column-major buffer of ``ROW_GROUP_ROWS``
    rows, reused for the next: no copy of the whole trial is made (on this project's
    virtual machines, touching 50 MB of fresh memory took 0.6 s)."""
    names = column_names()
    schema = columns_schema()
    meta = {"software_version": __version__, **meta}
    schema = schema.with_metadata({META_KEY: json.dumps(meta).encode()})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".parquet.partial")
    buffer = np.empty((len(names), ROW_GROUP_ROWS))
    wrote = False
    try:
        with pq.ParquetWriter(tmp, schema, **PARQUET_OPTIONS) as writer:
            for block in blocks:
                if block.ndim != 2 or block.shape[1] != len(names):
                    raise ValueError(f"rows must be (n, {len(names)}), got {block.shape}")
                for start in range(0, block.shape[0], ROW_GROUP_ROWS):
                    rows = block[start : start + ROW_GROUP_ROWS]
                    writer.write_table(_transposed(rows, buffer, schema))
                    wrote = True
            if not wrote:
                writer.write_table(schema.empty_table())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(path)
    return path


def _transposed(rows: np.ndarray, buffer: np.ndarray, schema: pa.Schema) -> pa.Table:
    """``rows`` (n, WIDTH) as a table of WIDTH columns, through ``buffer`` (WIDTH, ≥ n):
    each column a contiguous row of it, wrapped without a copy (and without pandas,
    which ``pa.array`` would import)."""
    n = rows.shape[0]
    columns = buffer[:, :n]
    np.copyto(columns, rows.T)
    arrays = [
        pa.Array.from_buffers(pa.float64(), n, [None, pa.py_buffer(columns[i])])
        for i in range(columns.shape[0])
    ]
    return pa.Table.from_arrays(arrays, schema=schema)


def read_log(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Columns by name and the metadata written with them, from a finalised Parquet log
    or from a chunked stream (``.arrows``) that a crash left behind."""
    path = Path(path)
    if not path.is_file():
        raise LogError(f"no trial log at {path}")
    if path.suffix == STREAM_SUFFIX:
        try:
            columns, meta, _ = read_stream(path)
        except RecordingError as exc:
            raise LogError(str(exc)) from exc
        return columns, meta
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise LogError(f"{path} is not a readable Parquet file: {exc}") from exc
    raw = (table.schema.metadata or {}).get(META_KEY)
    meta = json.loads(raw) if raw else {}
    return {name: table.column(name).to_numpy() for name in table.column_names}, meta
