import numpy as np
import pytest

from haptwin.control.ipc.layout import FAULT_BITS, INDEX, WIDTH, bits, column_names, field, unbits
from haptwin.control.ipc.ring import RingError, TelemetryReader, TelemetryRing


@pytest.fixture
def ring():
    r = TelemetryRing.create(capacity=16)
    yield r
    r.close()


def row(k):
    out = np.zeros(WIDTH)
    out[INDEX["tick"]] = k
    return out


def test_rows_come_back_in_order_and_only_once(ring):
    reader = TelemetryReader(ring)
    for k in range(5):
        ring.write(row(k))
    got = reader.poll()
    np.testing.assert_array_equal(field(got, "tick"), [0, 1, 2, 3, 4])
    assert len(reader.poll()) == 0
    ring.write(row(5))
    np.testing.assert_array_equal(field(reader.poll(), "tick"), [5])


def test_a_lapped_reader_is_told_how_many_rows_it_lost(ring):
    reader = TelemetryReader(ring)
    for k in range(40):
        ring.write(row(k))
    got = reader.poll()
    assert reader.lost == 40 - 16
    np.testing.assert_array_equal(field(got, "tick"), np.arange(24, 40))


def test_attach_sees_the_same_rows_and_rejects_strangers(ring):
    other = TelemetryRing.attach(ring.name)
    ring.write(row(7))
    assert field(TelemetryReader(other).latest() if False else other.rows[0], "tick") == 7
    other.close()
    with pytest.raises(RingError):
        TelemetryRing.attach("haptwin-no-such-ring")


def test_layout_names_and_bit_masks():
    names = column_names()
    assert len(names) == WIDTH == len(set(names))
    assert names[INDEX["q_m"]] == "q_m_0" and names[INDEX["q_m"] + 6] == "q_m_6"
    mask = bits(["stale_packet", "estop"], FAULT_BITS)
    assert unbits(mask, FAULT_BITS) == ["estop", "stale_packet"]


def test_heartbeat_age(ring):
    assert ring.heartbeat_age() == float("inf")
    ring.beat()
    assert ring.heartbeat_age() < 1.0
