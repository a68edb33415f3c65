"""Per-tick trial data in memory, in the telemetry row layout (``control.ipc.layout``).

Rows are appended a tick at a time into preallocated blocks; no disk I/O. The console
side writes them to Parquet (``study.trial_log``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

from haptwin.control.ipc.layout import WIDTH, column_names


class TrialRecord:
    """Rows grown in blocks of ``block_rows``."""

    def __init__(self, block_rows: int = 10_000) -> None:
        self._block_rows = block_rows
        self._blocks: list[np.ndarray] = [np.empty((block_rows, WIDTH))]
        self._row = 0
        self.rows = 0

    def append(self, row: np.ndarray) -> None:
        """Add one tick: a (WIDTH,) row, copied."""
        if self._row == self._block_rows:
            self._blocks.append(np.empty((self._block_rows, WIDTH)))
            self._row = 0
        self._blocks[-1][self._row] = row
        self._row += 1
        self.rows += 1

    def blocks(self) -> Iterator[np.ndarray]:
        """The rows, in order, as the (≤ block_rows, WIDTH) blocks they are kept in (views)."""
        yield from self._blocks[:-1]
        yield self._blocks[-1][: self._row]

    def table(self) -> np.ndarray:
        """All rows as one (rows, WIDTH) array."""
        return np.concatenate(list(self.blocks()), axis=0)

    def columns(self) -> Mapping[str, np.ndarray]:
        """Every column by name, each a contiguous array built when first asked for.

        Not one (rows, WIDTH) copy: on a machine where fresh memory is slow to touch
        (a virtual machine that hands freed pages back to its host), copying a 27 s
        trial's 50 MB took 0.6 s; the columns an analysis reads cost a few ms."""
        return _Columns(self)


class _Columns(Mapping[str, np.ndarray]):
    """``TrialRecord.columns``: each column concatenated from the blocks on first access."""

    def __init__(self, record: TrialRecord) -> None:
        self._blocks = list(record.blocks())
        self._index = {name: i for i, name in enumerate(column_names())}
        self._built: dict[str, np.ndarray] = {}

    def __getitem__(self, name: str) -> np.ndarray:
        column = self._built.get(name)
        if column is None:
            i = self._index[name]
            column = np.concatenate([block[:, i] for block in self._blocks])
            self._built[name] = column
        return column

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)
