"""A trial log written from memory keeps every sample bit for bit, across the record's
blocks and the file's row groups, with its metadata."""

import numpy as np
import pyarrow.parquet as pq
import pytest

from haptwin.control.ipc.layout import WIDTH, column_names
from haptwin.sim.trial_record import TrialRecord
from haptwin.study.trial_log import ROW_GROUP_ROWS, LogError, read_log, write_log, write_table


def _record(rows: int, block_rows: int) -> tuple[TrialRecord, np.ndarray]:
    rng = np.random.default_rng(15)
    table = rng.standard_normal((rows, WIDTH)) * 10.0 ** rng.integers(-6, 6, size=WIDTH)
    if rows:
        table[rows // 2, 3] = np.nan
        table[0, 5] = np.inf
    record = TrialRecord(block_rows=block_rows)
    for row in table:
        record.append(row)
    return record, table


def test_every_sample_survives_blocks_and_row_groups(tmp_path):
    rows = 2 * ROW_GROUP_ROWS + 1234
    record, table = _record(rows, block_rows=ROW_GROUP_ROWS + 1000)  # groups cut inside blocks
    path = write_log(record, tmp_path / "log.parquet", {"trial_id": 7})
    columns, meta = read_log(path)
    assert meta["trial_id"] == 7 and "software_version" in meta
    assert list(columns) == column_names()
    for i, name in enumerate(column_names()):
        np.testing.assert_array_equal(columns[name], table[:, i])
    assert pq.ParquetFile(path).metadata.num_row_groups == 4  # 4096 + 1000, 4096 + 138
    in_memory = record.columns()
    for i in (0, 3, WIDTH - 1):
        np.testing.assert_array_equal(in_memory[column_names()[i]], table[:, i])
        assert in_memory[column_names()[i]].flags["C_CONTIGUOUS"]
    assert not (tmp_path / "log.parquet.partial").exists()


def test_an_empty_record_writes_an_empty_log(tmp_path):
    record, _ = _record(0, block_rows=100)
    columns, _ = read_log(write_log(record, tmp_path / "log.parquet", {}))
    assert len(columns) == WIDTH and all(len(c) == 0 for c in columns.values())


def test_rows_of_the_wrong_width_are_refused_and_leave_no_file(tmp_path):
    with pytest.raises(ValueError, match=f"must be \\(n, {WIDTH}\\)"):
        write_table(np.zeros((10, WIDTH - 1)), tmp_path / "log.parquet", {})
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(LogError):
        read_log(tmp_path / "log.parquet")
