import pytest

from haptwin.control.link import DelayedChannel
from haptwin.errors import ConfigError


def test_zero_delay_delivers_at_once_and_a_delay_holds_packets_back():
    now = DelayedChannel[int](0)
    now.send(1)
    assert now.latest() == 1
    late = DelayedChannel[int](3)
    for k in range(3):
        late.send(k)
        assert late.latest() is None
    late.send(3)
    assert late.latest() == 0


def test_a_cut_link_keeps_the_last_packet_and_delivers_no_more():
    link = DelayedChannel[int](0)
    link.send(1)
    link.cut()
    link.send(2)
    assert link.latest() == 1


def test_negative_delay_is_rejected():
    with pytest.raises(ConfigError):
        DelayedChannel(-1)
