"""The network link's sessions: the handshake, the per-session key, strict order, and
every replay refused (``control.ipc.link_session``). The test carries the messages
between the two ends (``outgoing`` → ``accept``); no network."""

from __future__ import annotations

import hashlib
import hmac
import struct

import numpy as np
import pytest

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.safety import Fault
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.hkdf import hkdf
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, Phase
from haptwin.control.ipc.link_session import (
    ANSWER_S,
    HEADER,
    MAC_BYTES,
    MESSAGE_BYTES,
    NO_NONCE,
    VERSION,
    LinkEnd,
)
from haptwin.control.lab_config import StartupConfig
from haptwin.control.model import ArmModel
from haptwin.errors import ConfigError
from tests.control.test_arm_loop import NEUTRAL, FakeDriver, run_to, state
from tests.control.test_arm_loop import record as arm_record

KEY = bytes(range(32))
TICK = RECORD["tick"]


class Clock:
    """A clock the test sets."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def record(value: float) -> np.ndarray:
    out = np.full(RECORD_WIDTH, value)
    out[TICK] = value
    return out


def carry(src: LinkEnd, dst: LinkEnd, rec: np.ndarray | None = None) -> list[bool]:
    """One tick of ``src``'s messages delivered to ``dst``: whether each was taken."""
    return [dst.accept(m) for m in src.outgoing(record(0.0) if rec is None else rec)]


def handshake(a: LinkEnd, b: LinkEnd) -> None:
    for _ in range(2):
        carry(a, b)
        carry(b, a)
    assert a.bound and b.bound


def nonces(message: bytes) -> tuple[bytes, bytes]:
    """(sender's, receiver's) nonce of a message."""
    fields = HEADER.unpack_from(message)
    return fields[3], fields[4]


def is_record(message: bytes) -> bool:
    return nonces(message)[1] != NO_NONCE


@pytest.fixture
def pair():
    """A master's and a slave's end with their own clocks, their session bound."""
    clocks = {"master": Clock(10.0), "slave": Clock(500.0)}
    ends = {role: LinkEnd(role, KEY, clock=clocks[role]) for role in clocks}
    handshake(ends["master"], ends["slave"])
    return ends, clocks


def test_the_ends_handshake_with_fresh_nonces_and_sign_with_the_key_derived_from_both():
    master, slave = LinkEnd("master", KEY), LinkEnd("slave", KEY)
    (hello,) = master.outgoing(record(1.0))  # nothing heard yet: a hello alone
    assert not slave.accept(hello) and slave.latest() is None  # a hello carries no record
    slave_hello, first = slave.outgoing(record(2.0))  # and a record for the master's nonce
    assert not master.accept(slave_hello)
    assert master.accept(first) and master.latest()[TICK] == 2.0 and master.bound
    (data,) = master.outgoing(record(3.0))  # bound: one message a tick
    assert slave.accept(data) and slave.bound and slave.sessions == 1
    m_nonce, s_nonce = nonces(data)
    assert m_nonce == nonces(hello)[0] and s_nonce == nonces(slave_hello)[0]
    assert nonces(first) == (s_nonce, m_nonce)
    # the signature is HMAC-SHA256 under HKDF(lab key, salt = master nonce ‖ slave nonce)
    key = hkdf(KEY, m_nonce + s_nonce, b"haptwin link v2 session")
    assert hmac.digest(key, data[:-MAC_BYTES], hashlib.sha256) == data[-MAC_BYTES:]
    # the lab key itself signs no record: a record signed with it is refused
    resigned = data[:-MAC_BYTES] + hmac.digest(KEY, data[:-MAC_BYTES], hashlib.sha256)
    assert not slave.accept(resigned) and slave.refused["bad_signature"] == 1
    # another pair of the same lab draws other nonces: another key, another session
    m2, s2 = LinkEnd("master", KEY), LinkEnd("slave", KEY)
    handshake(m2, s2)
    (other,) = m2.outgoing(record(4.0))
    assert set(nonces(other)).isdisjoint({m_nonce, s_nonce})
    assert not slave.accept(other) and slave.refused["other_session"] == 1


def test_a_record_crosses_whole_and_the_newest_is_kept(pair):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    received = master.stats.received
    for value in (1.0, 2.0, 3.0):
        assert carry(slave, master, record(value)) == [True]
    assert np.array_equal(master.latest(), record(3.0))
    assert master.stats.received == received + 3 and master.stats.loss == 0.0


def test_the_delay_is_half_the_round_trip_on_the_receivers_own_clock(pair):
    (ends, clocks) = pair
    master, slave = ends["master"], ends["slave"]
    (out,) = master.outgoing(record(1.0))  # sent at 10.000 on the master's clock
    clocks["slave"].t = 500.020
    assert slave.accept(out)
    clocks["slave"].t = 500.023  # held 3 ms, then answered
    (back,) = slave.outgoing(record(2.0))
    clocks["master"].t = 10.047
    assert master.accept(back)
    # round trip 10.047 − 10.000 − 0.003 = 44 ms, one way 22 ms: the clocks' 490 s
    # offset does not enter
    assert master.stats.delay_s == pytest.approx(0.022, abs=1e-9)


def test_losses_are_counted_from_the_gaps_and_a_late_message_is_refused(pair):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    before = master.stats.received, master.stats.highest_seq
    messages = [slave.outgoing(record(float(i)))[0] for i in range(6)]
    for i in (0, 1, 2, 5):
        assert master.accept(messages[i])
    assert master.stats.received - before[0] == 4
    assert master.stats.highest_seq - before[1] == 6  # two of six never came
    assert not master.accept(messages[3])  # overtaken by 5: never used
    assert master.refused["replayed"] == 1 and master.latest()[TICK] == 5.0


@pytest.mark.parametrize(
    ("spoil", "reason"),
    [
        (lambda m: m[:-1] + bytes([m[-1] ^ 1]), "bad_signature"),  # its signature
        (
            lambda m: m[: HEADER.size] + bytes([m[HEADER.size] ^ 1]) + m[HEADER.size + 1 :],
            "bad_signature",
        ),  # a value of the record
        (lambda m: m[:-8], "malformed"),  # cut short
        (lambda m: b"", "malformed"),  # empty
    ],
    ids=["signature", "record", "short", "empty"],
)
def test_a_spoiled_message_is_refused_and_changes_nothing(pair, spoil, reason):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    assert carry(slave, master, record(1.0)) == [True]
    received = master.stats.received
    assert not master.accept(spoil(slave.outgoing(record(9.0))[0]))
    assert master.refused[reason] == 1 and master.rejected == 1
    assert master.latest()[TICK] == 1.0 and master.stats.received == received
    assert carry(slave, master, record(2.0)) == [True]  # the next one is taken


@pytest.mark.parametrize("change", ["version", "width"])
def test_a_record_of_another_version_or_width_is_refused_naming_both(pair, change):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    message = bytearray(slave.outgoing(record(3.0))[0])
    if change == "version":
        struct.pack_into("<H", message, 4, VERSION + 1)
        theirs = f"version {VERSION + 1}, {MESSAGE_BYTES} bytes"
    else:
        message += bytes(16)  # a record two fields wider
        theirs = f"version {VERSION}, {MESSAGE_BYTES + 16} bytes"
    assert master.mismatch == ""
    assert not master.accept(bytes(message))
    assert master.refused["malformed"] == 1 and master.latest()[TICK] == 0.0
    assert master.mismatch.startswith(f"the slave's link records are {theirs} a message")
    assert f"this master's are version {VERSION}, {MESSAGE_BYTES} bytes" in master.mismatch
    assert carry(slave, master, record(4.0)) == [True]  # a right one is still taken


def test_a_message_signed_with_another_key_or_from_the_same_role_is_refused():
    master = LinkEnd("master", KEY)
    stranger = LinkEnd("slave", bytes(32))
    other_master = LinkEnd("master", KEY)
    assert len(stranger.outgoing(record(1.0))[0]) == MESSAGE_BYTES
    assert carry(stranger, master) == [False]
    assert carry(other_master, master) == [False]
    assert master.refused == {
        "malformed": 1,
        "bad_signature": 1,
        "other_session": 0,
        "replayed": 0,
    }
    assert master.latest() is None and not master.bound
    assert not master.outgoing(record(0.0))[1:]  # no answer to either: nobody heard


@pytest.mark.chaos
def test_replayed_link_an_earlier_master_sessions_messages_are_refused_and_the_real_ones_taken():
    slave = LinkEnd("slave", KEY)
    earlier = LinkEnd("master", KEY)  # an earlier master process; its session is recorded
    handshake(earlier, slave)
    recorded = [m for i in range(50) for m in earlier.outgoing(record(100.0 + i))]
    assert len(recorded) == 50 and all(is_record(m) for m in recorded)
    master = LinkEnd("master", KEY)  # the real master's process, started since
    handshake(master, slave)
    assert slave.sessions == 2
    for i, old in enumerate(recorded):  # the recording played in between the real records
        assert not slave.accept(old)
        assert carry(master, slave, record(float(i))) == [True]
        assert slave.latest()[TICK] == float(i)
    assert slave.refused["other_session"] == 50 and slave.rejected == 50
    for i in range(5):  # the real master's next messages
        assert carry(master, slave, record(60.0 + i)) == [True]
    assert slave.latest()[TICK] == 64.0 and slave.sessions == 2


@pytest.mark.chaos
def test_replayed_link_a_stream_played_to_a_freshly_started_receiver_is_refused():
    earlier_master, earlier_slave = LinkEnd("master", KEY), LinkEnd("slave", KEY)
    stream = []  # all the earlier master sent, its hello included
    for i in range(50):
        out = earlier_master.outgoing(record(float(i)))
        stream += out
        for m in out:
            earlier_slave.accept(m)
        carry(earlier_slave, earlier_master)
    assert earlier_slave.latest()[TICK] == 49.0
    records = sum(is_record(m) for m in stream)
    assert records == 49  # and one hello
    fresh = LinkEnd("slave", KEY)  # a receiver started since
    assert not any(fresh.accept(m) for m in stream)
    assert fresh.latest() is None and not fresh.bound and fresh.sessions == 0
    assert fresh.refused == {
        "malformed": 0,
        "bad_signature": 0,
        "other_session": records,
        "replayed": 0,
    }
    master = LinkEnd("master", KEY)  # the played hello's answers led nowhere; the real one
    handshake(master, fresh)
    assert carry(master, fresh, record(7.0)) == [True] and fresh.latest()[TICK] == 7.0
    assert not any(fresh.accept(m) for m in stream)  # and afterwards, still refused
    assert fresh.refused["other_session"] == 2 * records


@pytest.mark.chaos
def test_replayed_link_this_sessions_own_messages_played_again_are_refused(pair):
    (ends, _) = pair
    master, slave = ends["master"], ends["slave"]
    recorded = []
    for i in range(50):
        (m,) = master.outgoing(record(float(i)))
        assert slave.accept(m)
        recorded.append(m)
    received = slave.stats.received
    assert not any(slave.accept(m) for m in recorded)
    assert slave.refused["replayed"] == 50 and slave.rejected == 50
    assert slave.latest()[TICK] == 49.0 and slave.stats.received == received
    assert carry(master, slave, record(50.0)) == [True]
    assert not slave.accept(recorded[-1])  # the newest one again, too
    assert slave.refused["replayed"] == 51


def test_a_hello_played_again_while_bound_draws_answers_for_a_while_and_changes_nothing(pair):
    (ends, clocks) = pair
    master, slave = ends["master"], ends["slave"]
    (old_hello,) = LinkEnd("master", KEY).outgoing(record(0.0))
    assert not slave.accept(old_hello) and slave.rejected == 0  # a hello: no refusal
    ours, answer = slave.outgoing(record(1.0))  # the session's record, one for the hello
    assert nonces(ours)[1] == nonces(master.outgoing(record(0.0))[0])[0]
    assert nonces(answer)[1] == nonces(old_hello)[0] and nonces(answer)[0] != nonces(ours)[0]
    assert master.accept(ours) and not master.accept(answer)
    assert master.refused["other_session"] == 1
    clocks["slave"].t += ANSWER_S + 0.001
    assert len(slave.outgoing(record(2.0))) == 1  # no more answers to a silent nonce
    assert slave.sessions == 1 and carry(master, slave, record(3.0)) == [True]


@pytest.fixture(scope="module")
def model():
    return ArmModel()


@pytest.mark.chaos
def test_replayed_link_a_restarted_master_handshakes_again_and_the_slave_holds_meanwhile(model):
    loop = ArmLoop("slave", FakeDriver(model), CouplingConfig(), StartupConfig(), NEUTRAL)
    t = run_to(loop, NEUTRAL, Phase.COUPLED, Phase.ALIGN)
    master, slave = LinkEnd("master", KEY), LinkEnd("slave", KEY)
    handshake(master, slave)

    def tick(t: float, messages: list[bytes], reach_master: LinkEnd | None) -> np.ndarray:
        """The slave's tick: take what came, answer, step its arm loop."""
        for m in messages:
            slave.accept(m)
        for m in slave.outgoing(arm_record(NEUTRAL, t, Phase.COUPLED)):
            if reach_master is not None:
                reach_master.accept(m)
        return loop.step(state(NEUTRAL, t), slave.latest(), t)

    recorded = []
    for _ in range(50):  # coupled over the link
        t += 0.001
        out = master.outgoing(arm_record(NEUTRAL, t, Phase.COUPLED))
        recorded += out
        tick(t, out, master)
    assert not loop.safety.faults and loop.phase is Phase.COUPLED
    last = slave.latest()
    # the master's process dies: silence, then a new process's hellos, while its own
    # subscription is not up yet (the slave's answers do not reach it), and the old
    # session's recording played to the slave
    restarted = LinkEnd("master", KEY)
    away = NEUTRAL + 0.05  # where the new master stands: coupling would pull the slave
    for k in range(60):
        t += 0.001
        heard = restarted.outgoing(arm_record(away, t, Phase.COUPLED)) if k >= 30 else []
        tau = tick(t, [*heard, recorded[k % 50]], None)
    assert Fault.STALE_PACKET in loop.safety.faults
    assert "no news from the master arm" in loop.reason
    assert slave.sessions == 1 and np.array_equal(slave.latest(), last)  # no news taken
    assert slave.refused["replayed"] == 60  # the recording, refused all along
    # the new master hears the slave: the handshake completes, the slave follows it
    for _ in range(100):
        t += 0.001
        tau = tick(t, restarted.outgoing(arm_record(away, t, Phase.COUPLED)), restarted)
        assert np.max(np.abs(tau)) < 1e-9  # the damped stop of an arm at rest, not coupling
    assert slave.sessions == 2 and restarted.bound
    assert np.allclose(slave.latest()[RECORD["q"]], away)
    assert Fault.STALE_PACKET in loop.safety.faults  # held: only a reset lifts the stop
    assert not any(slave.accept(m) for m in recorded)  # the old session is gone for good
    assert slave.refused["other_session"] == 50


def test_a_short_key_or_an_unknown_role_is_refused():
    with pytest.raises(ConfigError, match="link.key"):
        LinkEnd("master", b"short")
    with pytest.raises(ConfigError, match="role"):
        LinkEnd("observer", KEY)
