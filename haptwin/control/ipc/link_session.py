"""The network link's sessions: a handshake, a key per session, strictly ordered records.

Zenoh over TCP is plain text: anyone on the lab network can record the link. So an end
of the link (``LinkEnd``) takes a record only if it was signed for a session that this
end opened itself, and only once:

- **Handshake.** For every session it opens, an end draws a fresh random nonce
  (``NONCE_BYTES``) and offers it in a *hello* until the other end's records arrive.
  An end that heard the other's nonce sends its records under the session key of both
  nonces; the first record an end takes under a key that holds its own nonce binds the
  session to the sender's nonce. The session key is HKDF-SHA256 (``control.ipc.hkdf``,
  RFC 5869) of the lab's link key, salted with the master's and the slave's nonces
  (``session_key``).
- **Order.** Every record carries a sequence number, strictly increasing within its
  session; one at or below the newest taken is refused (``replayed``): this session's
  own stream played again moves nothing.
- **Freshness.** A record signed for any other session, an earlier one or one played
  to a freshly started end, is refused (``other_session``): its key holds a nonce this
  end never drew, or one it has dropped.
- **Restart.** A hello with a new nonce while a session is bound (the other process
  restarted, or someone plays an old hello) opens a second session beside it, with a
  fresh nonce of ours, answered for ``ANSWER_S`` after each such hello. The bound session
  goes on until a record arrives under the new one, which only an end that holds the
  lab key and heard our new nonce can make; then the old one is dropped for good. Until
  then this end's loop has no news: the arm loop's stale-packet watchdog holds the arm
  in the damped stop, as for any silent link, and only the console's reset lifts it.

A hello carries no record and is signed with a key derived from the lab key alone; a
played-again hello only draws records nobody can answer. Every refusal is counted by
reason (``refusals``, in ``layout.LINK_REFUSALS`` order).

Each record message also carries the sender's clock at sending and the echo of the
newest message it took from us (that message's send time and how long the sender held
it): the receiver gets the round trip on its own clock, ``now − echo_time − echo_hold``,
and takes half of it as the one-way delay (``LinkStats``). No clock is shared.

Nothing here touches the network (``control.ipc.net_peer`` carries the bytes).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import secrets
import struct
import time
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.ipc.hkdf import hkdf
from haptwin.control.ipc.lab_link import RECORD_WIDTH, ROLES
from haptwin.control.ipc.lab_link import VERSION as LAB_LINK_VERSION
from haptwin.control.ipc.layout import LINK_REFUSALS
from haptwin.control.link.delay import LinkStats
from haptwin.errors import ConfigError

MAGIC = b"HTWL"
#: The messages' version: the record's (``lab_link.VERSION``), so that a record of another
#: layout is refused (``malformed``) however wide it is.
VERSION = LAB_LINK_VERSION
#: Length of a session nonce [bytes]: 128 random bits.
NONCE_BYTES = 16
#: The receiver's nonce of a hello (it has none yet).
NO_NONCE = bytes(NONCE_BYTES)
#: magic, version, sender's role, sender's nonce, receiver's nonce (``NO_NONCE``: a
#: hello), seq, send time, echo seq, echo time, echo hold
HEADER = struct.Struct(f"<4sHH{NONCE_BYTES}s{NONCE_BYTES}sqdqdd")
RECORD_BYTES = 8 * RECORD_WIDTH
MAC_BYTES = 32
MESSAGE_BYTES = HEADER.size + RECORD_BYTES + MAC_BYTES
#: Shortest link key [bytes]: 128 bits.
KEY_MIN_BYTES = 16
#: How long [s] after a new nonce's latest hello a bound end still sends it records.
ANSWER_S = 0.5

_HELLO_INFO = b"haptwin link v2 hello"
_SESSION_INFO = b"haptwin link v2 session"
_REFUSAL = {name: i for i, name in enumerate(LINK_REFUSALS)}


def session_key(lab_key: bytes, master_nonce: bytes, slave_nonce: bytes) -> bytes:
    """The key [32 bytes] that signs one session's records, both ways:
    ``HKDF-SHA256(IKM = lab key, salt = master nonce ‖ slave nonce)``."""
    return hkdf(lab_key, master_nonce + slave_nonce, _SESSION_INFO)


def hello_key(lab_key: bytes) -> bytes:
    """The key [32 bytes] that signs hellos (``HKDF-SHA256`` of the lab key alone)."""
    return hkdf(lab_key, b"", _HELLO_INFO)


@dataclass(slots=True)
class _Session:
    """One session as this end holds it."""

    own: bytes  # the nonce this end drew for it
    peer: bytes | None = None  # the other end's, once a record under both was taken
    target: bytes | None = None  # before that: the nonce of the latest hello heard
    heard_at: float = -math.inf  # when that hello came, on our clock [s]
    key: bytes = b""
    key_for: bytes = NO_NONCE  # the other end's nonce ``key`` was derived with
    send_seq: int = -1
    seq: int = -1  # the newest record taken
    first_seq: int = 0
    send_time: float = 0.0  # the newest record's, on the other end's clock [s]
    received_at: float = 0.0  # when we took it, on ours [s]
    stats: LinkStats = field(default_factory=LinkStats)


class LinkEnd:
    """One end of the network link's sessions (see the module docstring).

    Args:
        role: this end's arm, ``"master"`` or ``"slave"``.
        key: the lab's link key (at least ``KEY_MIN_BYTES`` bytes), the same at both ends.
        clock: the clock of send times and arrivals [s].
    """

    def __init__(self, role: str, key: bytes, clock=time.monotonic) -> None:
        if role not in ROLES:
            raise ConfigError("role", f"must be one of {ROLES}, got {role!r}")
        if not isinstance(key, bytes) or len(key) < KEY_MIN_BYTES:
            raise ConfigError("link.key", f"must be at least {KEY_MIN_BYTES} bytes")
        self.role = role
        self.peer_role = ROLES[1 - ROLES.index(role)]
        self._role_code = ROLES.index(role)
        self._lab_key = key
        self._hello_key = hello_key(key)
        self._clock = clock
        self._current = _Session(own=secrets.token_bytes(NONCE_BYTES))
        self._next: _Session | None = None
        self._buf = bytearray(MESSAGE_BYTES)
        self._record_view = np.ndarray(
            (RECORD_WIDTH,), dtype=np.float64, buffer=self._buf, offset=HEADER.size
        )
        self._signed = memoryview(self._buf)[: HEADER.size + RECORD_BYTES]
        self._latest = np.zeros(RECORD_WIDTH)
        self._have = False
        #: sessions bound so far (a new one: the other end's process restarted)
        self.sessions = 0
        #: Why the other end's messages cannot be read, in words, once one came from a
        #: haptwin whose link records differ (another version or width); ``""`` until then.
        self.mismatch = ""
        #: messages refused since this end started, by ``LINK_REFUSALS`` reason, (4,)
        self.refusals = np.zeros(len(LINK_REFUSALS))

    # -- sending ---------------------------------------------------------------------

    def outgoing(self, record: np.ndarray, now: float | None = None) -> list[bytes]:
        """This tick's messages carrying ``record`` (RECORD_WIDTH,): one to the bound
        session's other end; before a session is bound, a hello and a record for the
        nonce last heard; and while a new nonce's hellos come, a record for it too."""
        now = self._clock() if now is None else now
        cur, nxt = self._current, self._next
        if cur.peer is not None:
            out = [self._message(cur, cur.peer, record, now)]
        else:
            out = [self._message(cur, NO_NONCE, None, now)]
            if cur.target is not None:
                out.append(self._message(cur, cur.target, record, now))
        if nxt is not None and nxt.target is not None and now - nxt.heard_at <= ANSWER_S:
            out.append(self._message(nxt, nxt.target, record, now))
        return out

    def _message(
        self, session: _Session, receiver: bytes, record: np.ndarray | None, now: float
    ) -> bytes:
        """A signed message of ``session`` to ``receiver``'s nonce; a hello (no record)
        takes no sequence number, so the records' numbers have no gaps."""
        if record is not None:
            session.send_seq += 1
        held = now - session.received_at if session.seq >= 0 else 0.0
        HEADER.pack_into(
            self._buf, 0, MAGIC, VERSION, self._role_code, session.own, receiver,
            max(session.send_seq, 0), now, session.seq, session.send_time, held,
        )  # fmt: skip
        if record is None:
            self._record_view[:] = 0.0
            key = self._hello_key
        else:
            self._record_view[:] = record
            key = self._key(session, receiver)
        self._buf[-MAC_BYTES:] = hmac.digest(key, self._signed, hashlib.sha256)
        return bytes(self._buf)

    def _key(self, session: _Session, other: bytes) -> bytes:
        """``session``'s key with the other end's nonce ``other`` (derived once, then kept)."""
        if session.key_for != other:
            if self.role == "master":
                session.key = session_key(self._lab_key, session.own, other)
            else:
                session.key = session_key(self._lab_key, other, session.own)
            session.key_for = other
        return session.key

    # -- receiving -------------------------------------------------------------------

    def accept(self, message: bytes, now: float | None = None) -> bool:
        """Take one received message: True if it carried a record that is now the newest
        of the session followed; a refused one is counted by its reason."""
        if len(message) != MESSAGE_BYTES:
            self._note_mismatch(message)
            return self._refuse("malformed")
        magic, version, role, sender, receiver, seq, sent, echo_seq, echo_time, echo_hold = (
            HEADER.unpack_from(message)
        )
        if magic == MAGIC and version != VERSION:
            self._note_mismatch(message)
        if magic != MAGIC or version != VERSION or role != 1 - self._role_code:
            return self._refuse("malformed")
        if sender == NO_NONCE:
            return self._refuse("malformed")
        now = self._clock() if now is None else now
        if receiver == NO_NONCE:  # a hello
            if not _signed_by(self._hello_key, message):
                return self._refuse("bad_signature")
            self._heard(sender, now)
            return False
        cur, nxt = self._current, self._next
        if receiver == cur.own:
            session = cur
        elif nxt is not None and receiver == nxt.own:
            session = nxt
        else:  # a nonce we never drew, or one of a session we dropped
            return self._refuse("other_session")
        if session.peer is not None and sender != session.peer:
            return self._refuse("other_session")
        if not _signed_by(self._key(session, sender), message):
            return self._refuse("bad_signature")
        if session.peer is None:  # the session's first record: it binds the session
            session.peer, session.first_seq = sender, seq
            if session is nxt:  # the other end restarted: its old session is gone
                self._current, self._next = nxt, None
            self.sessions += 1
        elif seq <= session.seq:
            return self._refuse("replayed")
        stats = session.stats
        round_trip = now - echo_time - echo_hold
        if echo_seq >= 0 and 0.0 <= round_trip < 60.0:
            stats.arrived(seq - session.first_seq, 0.5 * round_trip)
        else:  # nothing of ours echoed yet: count it, no delay to measure
            stats.arrived(seq - session.first_seq, stats.delay_s)
        session.seq, session.send_time, session.received_at = seq, sent, now
        self._latest[:] = np.frombuffer(message, np.float64, RECORD_WIDTH, HEADER.size)
        self._have = True
        return True

    def _heard(self, nonce: bytes, now: float) -> None:
        """A hello offering the other end's ``nonce``."""
        cur = self._current
        if cur.peer is None:
            cur.target, cur.heard_at = nonce, now
        elif nonce != cur.peer:  # a restarted other end, or an old hello played again
            if self._next is None:
                self._next = _Session(own=secrets.token_bytes(NONCE_BYTES))
            self._next.target, self._next.heard_at = nonce, now

    def _note_mismatch(self, message: bytes) -> None:
        """A message that starts as haptwin's but is of another version or width: say
        which, once (``mismatch``); it is refused as ``malformed`` all the same."""
        if self.mismatch or len(message) < 6 or message[:4] != MAGIC:
            return
        (theirs,) = struct.unpack_from("<H", message, 4)
        self.mismatch = (
            f"the {self.peer_role}'s link records are version {theirs}, {len(message)} bytes "
            f"a message; this {self.role}'s are version {VERSION}, {MESSAGE_BYTES} bytes: "
            "run the same haptwin on both hosts"
        )

    def _refuse(self, reason: str) -> bool:
        self.refusals[_REFUSAL[reason]] += 1
        return False

    # -- what the loop and the console read ------------------------------------------

    def latest(self, out: np.ndarray | None = None) -> np.ndarray | None:
        """The newest record taken (a copy, in ``out`` if given), ``None`` before the first."""
        if not self._have:
            return None
        buf = np.empty(RECORD_WIDTH) if out is None else out
        buf[:] = self._latest
        return buf

    @property
    def bound(self) -> bool:
        """A session is bound: records of the other end's current process arrive."""
        return self._current.peer is not None

    @property
    def stats(self) -> LinkStats:
        """Delay, jitter and loss of the session followed."""
        return self._current.stats

    @property
    def refused(self) -> dict[str, int]:
        """Messages refused since this end started, by reason."""
        return {name: int(n) for name, n in zip(LINK_REFUSALS, self.refusals, strict=True)}

    @property
    def rejected(self) -> int:
        """Messages refused since this end started, all reasons."""
        return int(self.refusals.sum())

    @property
    def latest_sent(self) -> float:
        """When the newest record taken was sent, on the sender's clock [s]."""
        return self._current.send_time

    @property
    def latest_seq(self) -> int:
        """Sequence number of the newest record taken in the session followed, -1 before."""
        return self._current.seq


def _signed_by(key: bytes, message: bytes) -> bool:
    """``message``'s signature (its last ``MAC_BYTES``) is HMAC-SHA256 under ``key``."""
    mac = hmac.digest(key, memoryview(message)[:-MAC_BYTES], hashlib.sha256)
    return hmac.compare_digest(mac, message[-MAC_BYTES:])
