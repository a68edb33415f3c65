"""A crash-safe per-tick log: an Arrow IPC stream written in flushed chunks.

Rows (the telemetry layout, float64) are buffered and written as one record batch per
``flush()``; each batch is flushed to the operating system and ``fsync``-ed, so a
SIGKILL of any process, or a power cut after the sync, leaves a stream whose every
complete batch is readable (``read_stream`` stops at a torn last batch). The stream's
schema carries the metadata known when it was opened; ``finalize`` writes the whole
trial to Parquet with the full metadata and removes the stream.

The stream holds each batch as one column ``rows``, a fixed-size list of ``WIDTH``
float64 per tick: the rows exactly as telemetry packed them, written without a copy.
A batch of the telemetry's named columns would cost one Arrow array per column
(about 240 of them) per flush, 2 ms a flush on a quiet machine, and that per-flush cost
was what lapped the recorder under load. The readers (``StreamBatches``) give the named
columns, converted in batches of ``READ_BATCH_ROWS`` rows; streams written before, with
the named columns, are read as they are.

A write that fails (a full disk: ``ENOSPC``) raises ``RecordingError``; what was synced
before stays readable.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
import pyarrow as pa

from haptwin import __version__
from haptwin.control.ipc.layout import WIDTH, column_names
from haptwin.errors import HaptwinError

META_KEY = b"haptwin"
STREAM_SUFFIX = ".arrows"
#: The stream's one column: each tick's row as a fixed-size list of WIDTH float64.
ROWS_COLUMN = "rows"
#: Rows per named-column batch the readers yield (the conversion's cost is per batch).
READ_BATCH_ROWS = 8192

Opener = Callable[[Path], IO[bytes]]


class RecordingError(HaptwinError):
    """The log could not be written (e.g. the disk is full); what was synced is kept."""


def columns_schema() -> pa.Schema:
    """The telemetry's named float64 columns (what readers and Parquet files hold)."""
    return pa.schema([pa.field(n, pa.float64()) for n in column_names()])


def _schema(meta: dict[str, Any]) -> pa.Schema:
    schema = pa.schema([pa.field(ROWS_COLUMN, pa.list_(pa.float64(), WIDTH))])
    return schema.with_metadata({META_KEY: json.dumps(meta).encode()})


def _named(blocks: list[np.ndarray], schema: pa.Schema) -> pa.RecordBatch:
    """One batch of named columns from row blocks (n, WIDTH)."""
    columns = np.ascontiguousarray(np.concatenate(blocks, axis=0).T)
    return pa.RecordBatch.from_arrays([pa.array(c) for c in columns], schema=schema)


def _open_binary(path: Path) -> IO[bytes]:
    return open(path, "xb")  # noqa: SIM115 - closed by ChunkLog.close


class ChunkLog:
    """Append rows, flush them in synced chunks.

    Args:
        path: the stream file (``…/log.arrows``); must not exist.
        meta: metadata stored in the stream's schema (trial id, start, software).
        opener: opens ``path`` for binary writing (tests inject a full disk here).
    """

    def __init__(self, path: Path, meta: dict[str, Any], opener: Opener = _open_binary) -> None:
        self.path = Path(path)
        self.rows = 0
        self.synced_rows = 0
        self.closed = False
        self._pending: list[np.ndarray] = []
        self._names = column_names()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = opener(self.path)
            self._schema = _schema({"software_version": __version__, **meta})
            self._writer = pa.ipc.new_stream(self._file, self._schema)
            self._sync()
        except OSError as exc:
            raise RecordingError(f"cannot start the trial log {self.path}: {exc}") from exc

    def append(self, rows: np.ndarray) -> None:
        """Buffer ``rows`` (n, WIDTH) until the next ``flush``."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != WIDTH:
            raise ValueError(f"rows must be (n, {WIDTH}), got {rows.shape}")
        if len(rows):
            self._pending.append(rows)
            self.rows += len(rows)

    def flush(self) -> None:
        """Write the buffered rows as one record batch and sync it to disk."""
        if self.closed or not self._pending:
            return
        block = np.ascontiguousarray(np.concatenate(self._pending, axis=0))
        self._pending.clear()
        # from_buffers: no copy, and no pandas (pa.array imports it on first use: 2.5 s
        # on the recorder's thread, measured)
        values = pa.Array.from_buffers(pa.float64(), block.size, [None, pa.py_buffer(block)])
        rows = pa.FixedSizeListArray.from_arrays(values, WIDTH)
        batch = pa.RecordBatch.from_arrays([rows], schema=self._schema)
        try:
            self._writer.write_batch(batch)
            self._sync()
        except OSError as exc:
            raise RecordingError(
                f"writing the trial log {self.path} failed after {self.synced_rows} rows: {exc}"
            ) from exc
        self.synced_rows = self.rows

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Flush what is buffered (best effort) and close the stream."""
        if self.closed:
            return
        try:
            self.flush()
        finally:
            self.closed = True
            try:
                self._writer.close()
                self._file.close()
            except OSError:
                pass  # a full disk may refuse the end-of-stream marker; the batches stay


class StreamBatches:
    """The stream's rows as batches of named columns, one at a time (memory-mapped: a
    long trial is never read into memory whole; ``schema`` is the named columns').
    ``complete`` turns ``False`` when iteration stopped at a torn last batch (a killed
    writer); every complete batch before it is yielded."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.complete = True
        try:
            self._source = pa.memory_map(str(self.path), "r")
            self._reader = pa.ipc.open_stream(self._source)
        except (pa.ArrowInvalid, OSError) as exc:
            raise RecordingError(f"{self.path} is not an Arrow stream: {exc}") from exc
        stored = self._reader.schema
        raw = (stored.metadata or {}).get(META_KEY)
        self.meta: dict[str, Any] = json.loads(raw) if raw else {}
        self._packed = stored.names == [ROWS_COLUMN]
        self.schema: pa.Schema = columns_schema() if self._packed else stored

    def _raw(self) -> Iterator[pa.RecordBatch]:
        while True:
            try:
                yield self._reader.read_next_batch()
            except StopIteration:
                return
            except (pa.ArrowInvalid, OSError):
                self.complete = False
                return

    def __iter__(self) -> Iterator[pa.RecordBatch]:
        try:
            if not self._packed:
                yield from self._raw()
                return
            blocks: list[np.ndarray] = []
            held = 0
            for batch in self._raw():
                values = batch.column(0).flatten().to_numpy()
                blocks.append(values.reshape(-1, WIDTH))
                held += batch.num_rows
                if held >= READ_BATCH_ROWS:  # whole batches of READ_BATCH_ROWS rows
                    rows = np.concatenate(blocks, axis=0)
                    full = held - held % READ_BATCH_ROWS
                    for start in range(0, full, READ_BATCH_ROWS):
                        yield _named([rows[start : start + READ_BATCH_ROWS]], self.schema)
                    blocks, held = [rows[full:]], held - full
            if held:
                yield _named(blocks, self.schema)
        finally:
            self._source.close()


def read_stream(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any], bool]:
    """Columns, metadata, and ``False`` when the last batch was torn. A stream cut
    mid-batch (a killed writer) yields every complete batch before the cut."""
    stream = StreamBatches(path)
    table = pa.Table.from_batches(list(stream), schema=stream.schema)
    columns = {name: table.column(name).to_numpy() for name in table.column_names}
    return columns, stream.meta, stream.complete
