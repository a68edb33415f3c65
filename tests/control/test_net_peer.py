"""The network link over Zenoh (``control.ipc.net_peer``); what its messages carry and
which ones an end takes is tested with ``LinkEnd`` (tests/control/test_link_session.py)."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH
from haptwin.control.ipc.net_peer import NetPeer
from haptwin.errors import ConfigError
from tests.ports import free_port

# Runs alone, after the other tests (tests/xdist_phases.py):
# a recorded 1 kHz Zenoh stream must keep its count.
pytestmark = pytest.mark.alone

KEY = bytes(range(32))


def record(value: float) -> np.ndarray:
    out = np.full(RECORD_WIDTH, value)
    out[RECORD["tick"]] = value
    return out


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
        assert master.sessions == slave.sessions == 1  # one handshake, then records only
    finally:
        slave.close()
        master.close()


_TICKS = itertools.count(1)


def _tick_until(ends: list[NetPeer], done, seconds: float = 10.0, each=None) -> bool:
    """Publish and read at both ends, about once a millisecond, until ``done()``; calls
    ``each()`` once a tick before the ends read."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        tick = float(next(_TICKS))  # rising across calls, as a process's tick count
        for end in ends:
            end.publish(record(tick))
        if each is not None:
            each()
        for end in ends:
            end.read()
        if done():
            return True
        time.sleep(0.001)
    return False


@pytest.mark.chaos
def test_replayed_link_over_zenoh_a_recorded_master_stream_moves_nothing():
    import zenoh

    from haptwin.control.ipc.net_peer import key_expr, zenoh_config

    master_ep, slave_ep = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    master = NetPeer("master", KEY, listen=(master_ep,))
    # the slave also listens, so that someone else on the network can reach it
    slave = NetPeer("slave", KEY, listen=(slave_ep,), connect=(master_ep,))
    recorder = zenoh.open(zenoh_config((), (master_ep,)))
    player = zenoh.open(zenoh_config((), (slave_ep,)))
    restarted = None
    try:
        tape = recorder.declare_subscriber(
            key_expr("lab", "master"), zenoh.handlers.RingChannel(4096)
        )
        play = player.declare_publisher(key_expr("lab", "master"))
        assert _tick_until([master, slave], lambda: slave.stats.received >= 300)
        recorded = []
        sample = tape.try_recv()
        while sample is not None:
            recorded.append(sample.payload.to_bytes())
            sample = tape.try_recv()
        assert len(recorded) >= 300
        # this session's own stream, played to the slave (a message a tick, so that
        # its ring keeps them all) while the master runs on
        tape_out = iter(recorded)
        ticks_taken = []

        def play_next() -> None:
            message = next(tape_out, None)
            if message is not None:
                play.put(message)
            taken = slave.latest()
            ticks_taken.append(taken[RECORD["tick"]])

        newest = slave.latest_seq
        assert _tick_until(
            [master, slave], lambda: slave.refused["replayed"] >= 250, each=play_next
        )
        assert slave.latest_seq > newest + 200  # the real master's records, taken
        assert np.all(np.diff(ticks_taken) >= 0)  # and never an older one of the tape
        # the master's process restarts where it listened: a new handshake, then the
        # earlier session's recording is refused as such
        master.close()
        restarted = NetPeer("master", KEY, listen=(master_ep,))
        assert _tick_until([restarted, slave], lambda: slave.sessions == 2, 20.0)
        other = slave.refused["other_session"]
        tape_out, ticks_taken = iter(recorded), []
        assert _tick_until(
            [restarted, slave],
            lambda: slave.refused["other_session"] - other >= 250,
            each=play_next,
        )
        assert slave.latest_seq > 200 and np.all(np.diff(ticks_taken) >= 0)
        assert slave.refused["bad_signature"] == slave.refused["malformed"] == 0
    finally:
        player.close()
        recorder.close()
        slave.close()
        (restarted or master).close()
