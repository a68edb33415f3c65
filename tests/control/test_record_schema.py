"""The lab-link record's fields are declared once (``lab_link.RECORD_FIELDS``, and
``lab_link.ROW_FIELDS`` for the ones the row carries): the shared-memory slot, the
network link's message and the trial's Parquet columns are all built from it, and a
record crosses each of them field by field."""

from __future__ import annotations

import numpy as np
import pytest

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.lab_link import RECORD, RECORD_FIELDS, RECORD_WIDTH, ROW_FIELDS, LabLink
from haptwin.control.ipc.layout import FIELDS, WIDTH, column_names
from haptwin.control.ipc.link_session import HEADER, MAC_BYTES, MESSAGE_BYTES, LinkEnd
from haptwin.control.lab_config import StartupConfig
from haptwin.control.model import ArmModel
from haptwin.runtime.lab_telemetry import fill_row
from haptwin.study.trial_log import columns_schema, read_log, write_table
from tests.control.test_arm_loop import NEUTRAL, FakeDriver
from tests.control.test_link_session import handshake

KEY = bytes(range(32))


def distinct_record(offset: float) -> np.ndarray:
    """A record whose every element differs from every other (and from the other arm's)."""
    return offset + np.arange(RECORD_WIDTH, dtype=float) * 0.5 + 1.0


def test_the_record_s_layout_is_its_declared_fields_in_order():
    assert RECORD_WIDTH == sum(width for _, width in RECORD_FIELDS)
    start = 0
    for name, width in RECORD_FIELDS:
        where = RECORD[name]
        if width == 1:
            assert where == start, name
        else:
            assert (where.start, where.stop) == (start, start + width), name
        start += width
    # every field the row carries is a record field, for the arms that have it
    assert set(ROW_FIELDS) <= dict(RECORD_FIELDS).keys()
    assert all(arms and set(arms) <= {"m", "s"} for arms in ROW_FIELDS.values())


def test_the_shared_memory_slot_carries_every_field():
    link = LabLink.create()
    try:
        for role, offset in (("master", 0.0), ("slave", 1000.0)):
            link.publish(role, distinct_record(offset))
        for role, offset in (("master", 0.0), ("slave", 1000.0)):
            got = link.read(role)
            assert got.shape == (RECORD_WIDTH,)
            for name, _ in RECORD_FIELDS:
                assert np.array_equal(got[RECORD[name]], distinct_record(offset)[RECORD[name]])
    finally:
        link.close()


def test_the_network_message_carries_the_whole_record_and_nothing_else():
    master, slave = LinkEnd("master", KEY), LinkEnd("slave", KEY)
    handshake(master, slave)
    record = distinct_record(0.0)
    (message,) = master.outgoing(record)
    assert len(message) == MESSAGE_BYTES == HEADER.size + 8 * RECORD_WIDTH + MAC_BYTES
    assert slave.accept(message)
    got = slave.latest()
    for name, _ in RECORD_FIELDS:
        assert np.array_equal(got[RECORD[name]], record[RECORD[name]]), name


def test_the_parquet_columns_of_each_arm_are_the_record_s_fields(tmp_path):
    widths = dict(FIELDS)
    names = column_names()
    schema = columns_schema()
    assert schema.names == names and len(names) == WIDTH
    record_widths = dict(RECORD_FIELDS)
    for name, arms in ROW_FIELDS.items():
        for arm in arms:
            assert widths[f"{name}_{arm}"] == record_widths[name], (name, arm)
    # a record of each arm through the master's telemetry row into a trial's Parquet log
    loop = ArmLoop("master", FakeDriver(ArmModel()), CouplingConfig(), StartupConfig(), NEUTRAL)
    own, peer = distinct_record(0.0), distinct_record(1000.0)
    row = fill_row(np.zeros(WIDTH), loop, own, peer, 0)
    columns, _ = read_log(write_table(row[None, :], tmp_path / "log.parquet", {}))
    for name, arms in ROW_FIELDS.items():
        for arm, source in (("m", own), ("s", peer)):
            if arm not in arms:
                continue
            want = np.atleast_1d(source[RECORD[name]])
            stem = f"{name}_{arm}"
            got = (
                [columns[stem]]
                if len(want) == 1
                else [columns[f"{stem}_{i}"] for i in range(len(want))]
            )
            assert np.array_equal(np.concatenate(got), want), stem


@pytest.mark.parametrize("name", ["saturation", "saturation_count"])
def test_a_field_only_the_slave_has_is_a_slave_column_only(name):
    assert ROW_FIELDS[name] == ("s",)
    assert f"{name}_s" in dict(FIELDS) and f"{name}_m" not in dict(FIELDS)
