"""The network link between the two arm processes: Zenoh, signed, polled from the loop.

With the arms on two PCs (or to test that path on one), each arm process sends its
lab-link record (``lab_link.RECORD``) to the other every tick over Zenoh, and takes the
newest record that arrived when its loop asks (``NetPeer.read``). Received samples wait
in a Zenoh ring channel and are taken with ``try_recv``: no Python callback runs, so a
loop that holds the GIL starves nothing.

Each message carries, besides the record:

- a boot id (random per process start) and a sequence number: the receiver keeps only
  newer messages of the boot it follows, counts losses from the gaps, and takes a new
  boot only once (a replayed old stream is refused);
- the sender's clock at sending, and the echo of the newest message it had from us
  (that message's send time and how long the sender held it): the receiver gets the
  round trip on its own clock, ``now − echo_time − echo_hold``, and takes half of it
  as the one-way delay. No clock is shared between the hosts;
- an HMAC-SHA256 over everything with the lab's link key: a message from anyone without
  the key is dropped and counted (``rejected``), so the port the master listens on
  moves nothing without the key.

The receiver's measurements (``LinkStats``: delay, jitter, loss) go to telemetry like
the simulated link's. Resolution is the tick: a message waits up to one tick before
each side's loop takes it.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import struct
import time
from dataclasses import dataclass

import numpy as np

from haptwin.control.ipc.lab_link import RECORD_WIDTH, ROLES
from haptwin.control.link import LinkStats
from haptwin.errors import ConfigError, HaptwinError

MAGIC = b"HTWL"
VERSION = 1
#: magic, version, role, boot id, seq, send time, echo seq, echo time, echo hold
HEADER = struct.Struct("<4sHHQqdqdd")
RECORD_BYTES = 8 * RECORD_WIDTH
MAC_BYTES = 32
MESSAGE_BYTES = HEADER.size + RECORD_BYTES + MAC_BYTES
#: Shortest link key [bytes]: 128 bits.
KEY_MIN_BYTES = 16
#: Samples the subscriber holds between two polls (the oldest are dropped first).
RING_CAPACITY = 64
#: Boot ids remembered, so that a replayed stream of an earlier boot is refused.
_BOOTS_KEPT = 64


class NetLinkError(HaptwinError):
    """The network link could not be opened."""


def key_expr(lab: str, role: str) -> str:
    """The Zenoh key a side's records travel on: ``haptwin/<lab>/<role>/record``."""
    return f"haptwin/{lab}/{role}/record"


def zenoh_config(listen: tuple[str, ...], connect: tuple[str, ...]):
    """A peer-mode Zenoh configuration that talks only to the endpoints given (no
    multicast scouting, no gossip: the arms find each other where the lab says)."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    return config


@dataclass(slots=True)
class _Peer:
    """What the receiver follows of the other side's stream."""

    boot: int = 0
    seq: int = -1
    first_seq: int = 0
    send_time: float = 0.0  # the newest message's, on the peer's clock
    received_at: float = 0.0  # when we took it, on ours


class NetPeer:
    """One arm process's end of the network link (see the module docstring).

    Args:
        role: this process's arm, ``"master"`` or ``"slave"``.
        key: the lab's link key (at least ``KEY_MIN_BYTES`` bytes), the same on both sides.
        listen: endpoints this side listens on (the master's, e.g. ``"tcp/0.0.0.0:7447"``).
        connect: endpoints of the other side to connect to (the slave's).
        lab: the lab's name in the key expressions.
        clock: the clock of send times and arrivals [s].
    """

    def __init__(
        self,
        role: str,
        key: bytes,
        listen: tuple[str, ...] = (),
        connect: tuple[str, ...] = (),
        lab: str = "lab",
        clock=time.monotonic,
    ) -> None:
        if role not in ROLES:
            raise ConfigError("role", f"must be one of {ROLES}, got {role!r}")
        if not isinstance(key, bytes) or len(key) < KEY_MIN_BYTES:
            raise ConfigError("link.key", f"must be at least {KEY_MIN_BYTES} bytes")
        import zenoh

        self.role = role
        self.peer_role = ROLES[1 - ROLES.index(role)]
        self._key = key
        self._clock = clock
        self._boot = secrets.randbits(63)
        self._seq = -1
        self._role_code = ROLES.index(role)
        self._buf = bytearray(MESSAGE_BYTES)
        self._record_view = np.ndarray(
            (RECORD_WIDTH,), dtype=np.float64, buffer=self._buf, offset=HEADER.size
        )
        self._signed = memoryview(self._buf)[: HEADER.size + RECORD_BYTES]
        self._latest = np.zeros(RECORD_WIDTH)
        self._have = False
        self._peer = _Peer()
        self._boots: list[int] = []
        self.stats = LinkStats()
        #: messages dropped: wrong size, version, signature, sender, or an old boot
        self.rejected = 0
        #: messages of the followed boot that arrived after a newer one (not used)
        self.stale = 0
        try:
            self._session = zenoh.open(zenoh_config(listen, connect))
        except zenoh.ZError as exc:
            raise NetLinkError(
                f"the network link could not open {listen or connect}: {exc}"
            ) from None
        self._publisher = self._session.declare_publisher(
            key_expr(lab, role),
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        self._subscriber = self._session.declare_subscriber(
            key_expr(lab, self.peer_role), zenoh.handlers.RingChannel(RING_CAPACITY)
        )

    # -- sending ---------------------------------------------------------------------

    def encode(self, record: np.ndarray, now: float | None = None) -> bytes:
        """The signed message that carries ``record`` (RECORD_WIDTH,) as the next one."""
        now = self._clock() if now is None else now
        self._seq += 1
        peer = self._peer
        held = now - peer.received_at if peer.seq >= 0 else 0.0
        echo_seq = peer.seq if peer.seq >= 0 else -1
        HEADER.pack_into(
            self._buf, 0, MAGIC, VERSION, self._role_code, self._boot, self._seq, now,
            echo_seq, peer.send_time, held,
        )  # fmt: skip
        self._record_view[:] = record
        self._buf[-MAC_BYTES:] = hmac.digest(self._key, self._signed, hashlib.sha256)
        return bytes(self._buf)

    def publish(self, record: np.ndarray) -> None:
        """Send this tick's record to the other side (dropped, not queued, when the
        network cannot take it)."""
        self._publisher.put(self.encode(record))

    # -- receiving -------------------------------------------------------------------

    def accept(self, message: bytes, now: float | None = None) -> bool:
        """Take one received message: True if it is the newest of the stream followed."""
        if len(message) != MESSAGE_BYTES:
            self.rejected += 1
            return False
        mac = hmac.digest(self._key, memoryview(message)[:-MAC_BYTES], hashlib.sha256)
        if not hmac.compare_digest(mac, message[-MAC_BYTES:]):
            self.rejected += 1
            return False
        magic, version, role, boot, seq, sent, echo_seq, echo_time, echo_hold = HEADER.unpack_from(
            message
        )
        if magic != MAGIC or version != VERSION or role != 1 - self._role_code:
            self.rejected += 1
            return False
        now = self._clock() if now is None else now
        peer = self._peer
        if boot != peer.boot:
            if boot in self._boots:  # an earlier boot's stream again: a replay
                self.rejected += 1
                return False
            self._boots = [*self._boots[-_BOOTS_KEPT + 1 :], boot]
            self._peer = peer = _Peer(boot=boot, first_seq=seq)
            self.stats = LinkStats()
        elif seq <= peer.seq:
            self.stale += 1
            return False
        round_trip = now - echo_time - echo_hold
        if echo_seq >= 0 and 0.0 <= round_trip < 60.0:
            self.stats.arrived(seq - peer.first_seq, 0.5 * round_trip)
        else:  # nothing of ours echoed yet: count it, no delay to measure
            self.stats.arrived(seq - peer.first_seq, self.stats.delay_s)
        peer.seq, peer.send_time, peer.received_at = seq, sent, now
        self._latest[:] = np.frombuffer(message, np.float64, RECORD_WIDTH, HEADER.size)
        self._have = True
        return True

    def read(self, out: np.ndarray | None = None) -> np.ndarray | None:
        """The other side's newest record that arrived (a copy in ``out``), or ``None``
        before the first. Takes everything waiting, without blocking."""
        now = self._clock()
        sample = self._subscriber.try_recv()
        while sample is not None:
            self.accept(sample.payload.to_bytes(), now)
            sample = self._subscriber.try_recv()
        if not self._have:
            return None
        buf = np.empty(RECORD_WIDTH) if out is None else out
        buf[:] = self._latest
        return buf

    @property
    def peer_boot(self) -> int:
        """The boot id of the other side's process followed, 0 before the first message."""
        return self._peer.boot

    @property
    def latest_sent(self) -> float:
        """When the newest record taken was sent, on the sender's clock [s]."""
        return self._peer.send_time

    @property
    def latest_seq(self) -> int:
        """Sequence number of the newest record taken, -1 before the first."""
        return self._peer.seq

    def close(self) -> None:
        """Undeclare and close the session."""
        try:
            self._subscriber.undeclare()
            self._publisher.undeclare()
        finally:
            self._session.close()
