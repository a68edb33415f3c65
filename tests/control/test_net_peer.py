"""The network link over Zenoh (``control.ipc.net_peer``); what its messages carry and
which ones an end takes is tested with ``LinkEnd`` (tests/control/test_link_session.py)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH
from haptwin.control.ipc.net_peer import NetPeer
from haptwin.errors import ConfigError
from tests.ports import free_port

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
