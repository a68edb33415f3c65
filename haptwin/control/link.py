"""The link between the two sides: here in-process, with an optional fixed delay."""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

from haptwin.errors import ConfigError

P = TypeVar("P")


class DelayedChannel(Generic[P]):
    """One direction of a link: a packet sent at tick k is delivered at tick k + delay.

    ``latest()`` is the newest delivered packet (``None`` before the first), as a
    receiver that keeps the last value it heard.
    """

    def __init__(self, delay_ticks: int = 0) -> None:
        if not isinstance(delay_ticks, int) or delay_ticks < 0:
            raise ConfigError("link.delay_ticks", f"must be an integer >= 0, got {delay_ticks!r}")
        self.delay_ticks = delay_ticks
        self._in_flight: deque[P] = deque()
        self._latest: P | None = None

    def send(self, packet: P) -> None:
        """Send one packet (call once per tick)."""
        self._in_flight.append(packet)
        while len(self._in_flight) > self.delay_ticks:
            self._latest = self._in_flight.popleft()

    def latest(self) -> P | None:
        """The newest packet that has arrived."""
        return self._latest

    def cut(self) -> None:
        """Lose everything in flight and stop delivering (a broken cable)."""
        self._in_flight.clear()
        self.delay_ticks = 1 << 62
