import numpy as np
import pytest

from haptwin.control.link.delay import DelayedChannel, LinkConfig, link_watchdog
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


def _deliveries(channel: DelayedChannel[int], ticks: int) -> list[int | None]:
    seen = []
    for k in range(ticks):
        channel.send(k)
        seen.append(channel.latest())
    return seen


def test_the_same_seed_gives_the_same_deliveries_and_another_seed_others():
    link = LinkConfig(delay_s=0.01, jitter_s=0.003, loss=0.1, seed=4)
    a = _deliveries(link.channel(0.001, 0), 2000)
    b = _deliveries(link.channel(0.001, 0), 2000)
    other = _deliveries(LinkConfig(0.01, 0.003, 0.1, seed=5).channel(0.001, 0), 2000)
    back = _deliveries(link.channel(0.001, 1), 2000)
    assert a == b
    assert a != other and a != back


def test_a_fixed_delay_is_measured_exactly_with_no_jitter_and_no_loss():
    channel = LinkConfig(delay_s=0.05).channel(0.001, 0)
    seen = _deliveries(channel, 200)
    # sent at tick k, it arrives at tick k + 50: the latest at tick 120 is packet 70
    assert seen[49] is None and seen[50] == 0 and seen[120] == 70
    assert channel.stats.delay_s == pytest.approx(0.05)
    assert channel.stats.jitter_s == 0.0
    assert channel.stats.received == 150 and channel.stats.loss == 0.0


def test_loss_and_jitter_are_measured_near_what_was_configured():
    channel = LinkConfig(delay_s=0.1, jitter_s=0.01, loss=0.05, seed=0).channel(0.001, 1)
    _deliveries(channel, 20000)
    stats = channel.stats
    assert stats.loss == pytest.approx(0.05, abs=0.01)
    # consecutive arrivals with independent delays: E|d1 − d2| = 2σ/√π
    assert stats.jitter_s == pytest.approx(2 * 0.01 / np.sqrt(np.pi), rel=0.25)
    assert 0.1 - 3 * 0.01 - 1e-9 <= stats.delay_s <= 0.1 + 3 * 0.01 + 1e-9


def test_a_packet_overtaken_by_a_newer_one_is_never_delivered_as_latest():
    channel = LinkConfig(delay_s=0.02, jitter_s=0.01, seed=1).channel(0.001, 0)
    newest = -1
    for k in range(3000):
        channel.send(k)
        got = channel.latest()
        if got is not None:
            assert got >= newest and got == channel.latest_seq
            newest = got
    assert newest > 2900


@pytest.mark.parametrize(
    "kwargs", [{"delay_s": -0.01}, {"jitter_s": 0.3}, {"loss": 0.6}, {"seed": -1}]
)
def test_impossible_link_settings_are_refused(kwargs):
    with pytest.raises(ConfigError):
        LinkConfig(**kwargs)


def test_the_watchdog_counts_from_the_worst_delay():
    link = LinkConfig(delay_s=0.1, jitter_s=0.02)
    assert link_watchdog(0.02, link) == pytest.approx(0.02 + 0.1 + 3 * 0.02)
    assert link_watchdog(0.02, LinkConfig()) == 0.02


def test_an_outage_delivers_nothing_for_its_ticks_then_delivers_again():
    channel = DelayedChannel(delay_ticks=2)
    for k in range(5):
        channel.send(k)
    assert channel.latest() == 2
    channel.outage(10)  # what was in flight (3, 4) is lost too
    for k in range(5, 15):
        channel.send(k)
        assert channel.latest() == 2
    for k in range(15, 18):
        channel.send(k)
    assert channel.latest() == 15  # sent after the outage, 2 ticks late


@pytest.mark.parametrize("seconds", [0, -1, 10.5, float("nan"), True, "2"])
def test_a_link_outage_command_outside_0_to_10_s_is_refused(seconds):
    from haptwin.control.ipc.commands import LinkOutage

    with pytest.raises(ConfigError, match="seconds"):
        LinkOutage(seconds)
