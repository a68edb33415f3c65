"""The network link's messages: signed, ordered, measured (``control.ipc.net_peer``)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH
from haptwin.control.ipc.net_peer import HEADER, MESSAGE_BYTES, NetPeer
from haptwin.errors import ConfigError
from tests.ports import free_port

KEY = bytes(range(32))


class Clock:
    """A clock the test sets."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def record(value: float) -> np.ndarray:
    out = np.full(RECORD_WIDTH, value)
    out[RECORD["tick"]] = value
    return out


@pytest.fixture
def pair():
    """A master's and a slave's end with their own clocks, no network between them: the
    test carries the messages (``encode`` → ``accept``)."""
    clocks = {"master": Clock(10.0), "slave": Clock(500.0)}
    ends = {role: NetPeer(role, KEY, clock=clocks[role]) for role in clocks}
    yield ends, clocks
    for end in ends.values():
        end.close()


def test_a_record_crosses_whole_and_the_newest_is_kept(pair):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    assert master.read() is None  # nothing before the first
    for value in (1.0, 2.0, 3.0):
        assert master.accept(slave.encode(record(value)))
    got = master.read()
    assert np.array_equal(got, record(3.0)) and master.latest_seq == 2
    assert master.stats.received == 3 and master.stats.loss == 0.0


def test_the_delay_is_half_the_round_trip_on_the_receivers_own_clock(pair):
    (ends, clocks) = pair
    master, slave = ends["master"], ends["slave"]
    out = master.encode(record(1.0))  # sent at 10.000 on the master's clock
    clocks["slave"].t = 500.020
    assert slave.accept(out)  # no echo of the slave's yet: no delay measured
    assert slave.stats.delay_s == 0.0
    clocks["slave"].t = 500.023  # held 3 ms, then answered
    back = slave.encode(record(2.0))
    clocks["master"].t = 10.047
    assert master.accept(back)
    # round trip 10.047 − 10.000 − 0.003 = 44 ms, one way 22 ms: the clocks' 490 s
    # offset does not enter
    assert master.stats.delay_s == pytest.approx(0.022, abs=1e-9)


def test_losses_are_counted_from_the_gaps_and_a_late_message_is_not_used(pair):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    messages = [slave.encode(record(float(i))) for i in range(6)]
    for i in (0, 1, 2, 5):
        assert master.accept(messages[i])
    assert master.stats.loss == pytest.approx(2 / 6)
    assert not master.accept(messages[3])  # overtaken by 5
    assert master.stale == 1
    assert master.read()[RECORD["tick"]] == 5.0


@pytest.mark.parametrize(
    "spoil",
    [
        lambda m: m[:-1] + bytes([m[-1] ^ 1]),  # its signature
        lambda m: m[: HEADER.size] + bytes([m[HEADER.size] ^ 1]) + m[HEADER.size + 1 :],  # a value
        lambda m: m[:-8],  # cut short
        lambda m: b"",  # empty
    ],
    ids=["signature", "record", "short", "empty"],
)
def test_a_spoiled_message_is_refused_and_changes_nothing(pair, spoil):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    assert master.accept(slave.encode(record(1.0)))
    assert not master.accept(spoil(slave.encode(record(9.0))))
    assert master.rejected == 1 and master.read()[RECORD["tick"]] == 1.0
    assert master.stats.received == 1


def test_a_message_signed_with_another_key_or_from_the_same_role_is_refused(pair):
    (ends, _) = pair
    master = ends["master"]
    stranger = NetPeer("slave", bytes(32))
    other_master = NetPeer("master", KEY)
    try:
        assert len(stranger.encode(record(1.0))) == MESSAGE_BYTES
        assert not master.accept(stranger.encode(record(1.0)))
        assert not master.accept(other_master.encode(record(1.0)))
    finally:
        stranger.close()
        other_master.close()
    assert master.rejected == 2 and master.read() is None


def test_a_restarted_peer_is_followed_and_a_replayed_old_stream_refused(pair):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    old = [slave.encode(record(float(i))) for i in range(3)]
    for m in old:
        assert master.accept(m)
    restarted = NetPeer("slave", KEY)  # a new process: a new boot id, seq from 0
    try:
        assert master.accept(restarted.encode(record(7.0)))
        assert master.stats.received == 1 and master.stats.loss == 0.0
        assert not master.accept(old[0])  # the old boot's stream again: a replay
        assert master.read()[RECORD["tick"]] == 7.0
    finally:
        restarted.close()


def test_a_short_key_is_refused():
    with pytest.raises(ConfigError, match="link.key"):
        NetPeer("master", b"short")
    with pytest.raises(ConfigError, match="role"):
        NetPeer("observer", KEY)


def test_two_ends_over_zenoh_tcp_exchange_records_and_measure_the_link():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    master = NetPeer("master", KEY, listen=(endpoint,))
    slave = NetPeer("slave", KEY, connect=(endpoint,))
    try:
        deadline = time.monotonic() + 10.0
        tick = 0
        while time.monotonic() < deadline and master.stats.received < 300:
            tick += 1
            slave.publish(record(float(tick)))
            master.publish(record(float(-tick)))
            slave.read()
            master.read()
            time.sleep(0.001)
        assert master.stats.received >= 300, "the slave's records did not arrive"
        got = master.read()
        assert 0 < got[RECORD["tick"]] <= tick
        assert slave.read()[RECORD["tick"]] < 0
        # a measured delay, on loopback well under the 2.8 ms worst case seen here
        assert 0.0 < master.stats.delay_s < 0.5
        assert master.rejected == slave.rejected == 0
    finally:
        slave.close()
        master.close()
