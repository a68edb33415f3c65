"""The network link between the two arm processes: Zenoh, per-session signed, polled.

With the arms on two PCs (or to test that path on one), each arm process sends its
lab-link record (``lab_link.RECORD``) to the other every tick over Zenoh, and takes the
newest record that arrived when its loop asks (``NetPeer.read``). Received samples wait
in a Zenoh ring channel and are taken with ``try_recv``: no Python callback runs, so a
loop that holds the GIL starves nothing.

What the messages carry, and which ones an end takes, is ``control.ipc.link_session``'s
(``LinkEnd``): a handshake of fresh nonces per session, a key per session derived from
the lab's link key (HKDF), a strictly increasing sequence number, and a count of every
message refused, by reason. A recorded stream, of an earlier session or of this one,
moves nothing, and so a port the master listens on moves nothing without the key.

The receiver's measurements (``LinkStats``: delay, jitter, loss) go to telemetry like
the simulated link's, with the refusals. Resolution is the tick: a message waits up to
one tick before each side's loop takes it.
"""

from __future__ import annotations

import json
import time

import numpy as np

from haptwin.control.ipc.link_session import LinkEnd
from haptwin.errors import HaptwinError

#: Samples the subscriber holds between two polls (the oldest are dropped first).
RING_CAPACITY = 64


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


class NetPeer(LinkEnd):
    """One arm process's end of the network link: a ``LinkEnd`` over Zenoh (see the
    module docstring).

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
        super().__init__(role, key, clock)  # checks the role and the key
        import zenoh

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

    def publish(self, record: np.ndarray) -> None:
        """Send this tick's record to the other side (``outgoing``: one message once a
        session is bound), dropped, not queued, when the network cannot take it."""
        for message in self.outgoing(record):
            self._publisher.put(message)

    def read(self, out: np.ndarray | None = None) -> np.ndarray | None:
        """The other side's newest record taken (a copy in ``out``), or ``None`` before
        the first. Takes everything waiting, without blocking."""
        now = self._clock()
        sample = self._subscriber.try_recv()
        while sample is not None:
            self.accept(sample.payload.to_bytes(), now)
            sample = self._subscriber.try_recv()
        return self.latest(out)

    def close(self) -> None:
        """Undeclare and close the session."""
        try:
            self._subscriber.undeclare()
            self._publisher.undeclare()
        finally:
            self._session.close()
