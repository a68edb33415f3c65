"""The chunked trial log: synced chunks survive a killed writer and a full disk."""

import numpy as np
import pytest

from haptwin.control.ipc.layout import WIDTH, column_names
from haptwin.study.recording.chunk_log import ChunkLog, RecordingError, read_stream
from haptwin.study.trial_log import LogError, read_log

from .full_disk import opener


def rows(start, n):
    block = np.zeros((n, WIDTH))
    block[:, 0] = (np.arange(n) + start) * 0.001
    block[:, 1:] = np.arange(WIDTH - 1) + start
    return block


def test_every_flushed_chunk_reads_back_losslessly(tmp_path):
    log = ChunkLog(tmp_path / "log.arrows", {"trial_id": 4})
    for k in range(5):
        log.append(rows(100 * k, 100))
        log.flush()
    assert log.synced_rows == 500
    columns, meta, clean = read_stream(log.path)  # read while still open: a live reader
    assert clean and meta["trial_id"] == 4 and "software_version" in meta
    np.testing.assert_array_equal(
        np.column_stack([columns[n] for n in column_names()]),
        np.concatenate([rows(100 * k, 100) for k in range(5)]),
    )
    log.close()


@pytest.mark.parametrize("cut", [1, 7, 2000])
def test_a_stream_cut_mid_chunk_keeps_every_whole_chunk(tmp_path, cut):
    log = ChunkLog(tmp_path / "log.arrows", {})
    for k in range(4):
        log.append(rows(100 * k, 100))
        log.flush()
    data = log.path.read_bytes()
    torn = tmp_path / "torn.arrows"
    torn.write_bytes(data[:-cut])  # what a SIGKILL during the 4th write leaves
    columns, _, clean = read_stream(torn)
    assert not clean
    assert len(columns["t"]) == 300
    cols, _ = read_log(torn)  # the console's reader takes streams too
    assert len(cols["t"]) == 300


def test_a_full_disk_raises_a_clear_error_and_keeps_what_was_synced(tmp_path):
    one_chunk = 100 * WIDTH * 8
    log = ChunkLog(tmp_path / "log.arrows", {}, opener=opener(room=int(3.5 * one_chunk)))
    for k in range(3):
        log.append(rows(100 * k, 100))
        log.flush()
    log.append(rows(300, 100))
    with pytest.raises(RecordingError, match="No space left on device") as info:
        log.flush()
    assert "after 300 rows" in str(info.value)
    log.close()
    columns, _, _ = read_stream(log.path)
    assert len(columns["t"]) == 300


def test_no_room_for_even_the_first_chunk_is_an_error(tmp_path):
    log = ChunkLog(tmp_path / "log.arrows", {}, opener=opener(room=10))
    log.append(rows(0, 10))
    with pytest.raises(RecordingError, match="after 0 rows"):
        log.flush()
    log.close()


def test_a_wrong_shape_or_a_missing_file_is_refused(tmp_path):
    log = ChunkLog(tmp_path / "log.arrows", {})
    with pytest.raises(ValueError, match="rows must be"):
        log.append(np.zeros((3, WIDTH - 1)))
    log.close()
    with pytest.raises(LogError, match="no trial log"):
        read_log(tmp_path / "nothing.arrows")
    (tmp_path / "junk.arrows").write_bytes(b"junk")
    with pytest.raises(LogError):
        read_log(tmp_path / "junk.arrows")


def test_rows_are_stored_packed_and_read_back_in_whole_batches_across_flushes(tmp_path):
    import pyarrow as pa

    from haptwin.study.recording.chunk_log import READ_BATCH_ROWS, ROWS_COLUMN, StreamBatches

    log = ChunkLog(tmp_path / "log.arrows", {})
    n = READ_BATCH_ROWS + 3 * 999  # flushes of 999 rows straddle the reader's batches
    for k in range(0, n, 999):
        log.append(rows(k, min(999, n - k)))
        log.flush()
    log.close()
    with pa.ipc.open_stream(pa.memory_map(str(log.path))) as raw:
        assert raw.schema.names == [ROWS_COLUMN]  # one packed column, not ~240 arrays
    stream = StreamBatches(log.path)
    sizes = [batch.num_rows for batch in stream]
    assert sizes == [READ_BATCH_ROWS, 3 * 999] and stream.complete
    assert stream.schema.names == column_names()
    columns, _, _ = read_stream(log.path)
    expected = np.concatenate([rows(k, min(999, n - k)) for k in range(0, n, 999)])
    np.testing.assert_array_equal(np.column_stack([columns[c] for c in column_names()]), expected)


def test_a_stream_of_named_columns_from_an_earlier_haptwin_still_reads(tmp_path):
    import pyarrow as pa

    schema = pa.schema([pa.field(c, pa.float64()) for c in column_names()])
    block = rows(0, 50)
    path = tmp_path / "log.arrows"
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_stream(sink, schema) as writer:
        writer.write_batch(
            pa.RecordBatch.from_arrays([pa.array(block[:, i]) for i in range(WIDTH)], schema=schema)
        )
    columns, _, clean = read_stream(path)
    assert clean
    np.testing.assert_array_equal(np.column_stack([columns[c] for c in column_names()]), block)
