"""The link between the two sides: here in-process, with a seeded model of a network.

One direction of the link is a ``DelayedChannel``. Each packet travels in an envelope with
its sequence number and the sender's tick; the channel gives it a one-way delay (a fixed
part plus seeded jitter) or loses it, and the receiving end measures what it saw
(``LinkStats``: delay, jitter, loss). The same seed gives the same deliveries, paced or
in batch, because everything is counted in ticks.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from haptwin.errors import ConfigError
from haptwin.ranges import Range

P = TypeVar("P")

#: The simulated link's settings as the console and ``SetLink`` give them (``LinkConfig``
#: checks the same bounds in seconds).
LINK_DELAY_MS = Range(0.0, 1000.0, unit="ms")
LINK_JITTER_MS = Range(0.0, 200.0, unit="ms")
LINK_LOSS = Range(0.0, 0.5)

#: Jitter draws are clipped at this many standard deviations (bounds the worst delay).
JITTER_CLIP = 3.0
#: Gain of the running jitter estimate (RFC 3550 §6.4.1 uses 1/16).
JITTER_GAIN = 1.0 / 16.0
#: Draws taken from the generator at a time (one call per block, not per packet).
_BLOCK = 1024


def _number(name: str, value: object, low: float, high: float, high_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(name, f"must be a finite number, got {value!r}")
    if value < low or value > high or (high_open and value == high):
        bound = f"[{low}, {high})" if high_open else f"[{low}, {high}]"
        raise ConfigError(name, f"must be in {bound}, got {value!r}")
    return float(value)


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """Impairments of the simulated link, the same in both directions.

    Attributes:
        delay_s: mean one-way delay [s].
        jitter_s: standard deviation of the one-way delay [s] (normal, clipped at
            ``JITTER_CLIP`` deviations and at zero delay).
        loss: probability that a packet is lost, independently per packet.
        seed: seeds both directions' draws (each direction its own stream).
    """

    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        _number("link.delay_s", self.delay_s, 0.0, LINK_DELAY_MS.high / 1000.0)
        _number("link.jitter_s", self.jitter_s, 0.0, LINK_JITTER_MS.high / 1000.0)
        _number("link.loss", self.loss, LINK_LOSS.low, LINK_LOSS.high)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("link.seed", f"must be an integer >= 0, got {self.seed!r}")

    def settings(self) -> dict[str, float]:
        """One-way delay and jitter [ms] and loss, as the console and ``SetLink`` give them."""
        return {
            "delay_ms": round(self.delay_s * 1000.0, 6),
            "jitter_ms": round(self.jitter_s * 1000.0, 6),
            "loss": self.loss,
        }

    @property
    def worst_delay_s(self) -> float:
        """The longest delay a delivered packet can have [s]."""
        return self.delay_s + JITTER_CLIP * self.jitter_s

    def channel(self, dt: float, direction: int) -> DelayedChannel:
        """One direction (0 master → slave, 1 slave → master) for ticks of ``dt`` [s]."""
        return DelayedChannel(
            round(self.delay_s / dt),
            self.jitter_s / dt,
            self.loss,
            seed=(self.seed, direction),
            dt=dt,
        )


@dataclass(slots=True)
class LinkStats:
    """What the receiving end of one direction measured.

    Attributes:
        received: packets that arrived (late, reordered ones too).
        highest_seq: highest sequence number that arrived, -1 before the first.
        delay_s: one-way delay of the latest arrival [s] (arrival tick − sender's tick).
        jitter_s: running mean of |Δ delay| between consecutive arrivals [s] (RFC 3550
            §6.4.1 interarrival jitter).
    """

    received: int = 0
    highest_seq: int = -1
    delay_s: float = 0.0
    jitter_s: float = 0.0

    @property
    def loss(self) -> float:
        """Fraction of the packets up to the highest arrived one that never arrived."""
        expected = self.highest_seq + 1
        return 0.0 if expected <= 0 else max(0.0, 1.0 - self.received / expected)

    def arrived(self, seq: int, delay_s: float) -> None:
        """Count one arrival with sequence number ``seq`` after ``delay_s``."""
        if self.received:
            self.jitter_s += JITTER_GAIN * (abs(delay_s - self.delay_s) - self.jitter_s)
        self.received += 1
        self.delay_s = delay_s
        self.highest_seq = max(self.highest_seq, seq)


class DelayedChannel(Generic[P]):
    """One direction of a link: a packet sent at tick k arrives at tick k + d, where d is
    ``delay_ticks`` plus a seeded jitter draw (rounded, never below 0), or never (with
    probability ``loss``).

    ``latest()`` is the newest packet that has arrived, by sequence number (a packet
    overtaken by a newer one is counted by ``stats`` but not used), ``None`` before the
    first: a receiver that keeps the last value it heard.

    Args:
        delay_ticks: mean one-way delay in ticks.
        jitter_ticks: standard deviation of the delay in ticks.
        loss: probability of losing a packet.
        seed: seed of the draws (anything ``numpy.random.default_rng`` takes).
        dt: tick length [s], for the measured delay in ``stats``.
    """

    def __init__(
        self,
        delay_ticks: int = 0,
        jitter_ticks: float = 0.0,
        loss: float = 0.0,
        seed: object = 0,
        dt: float = 0.001,
    ) -> None:
        if isinstance(delay_ticks, bool) or not isinstance(delay_ticks, int) or delay_ticks < 0:
            raise ConfigError("link.delay_ticks", f"must be an integer >= 0, got {delay_ticks!r}")
        self.delay_ticks = delay_ticks
        self.jitter_ticks = _number("link.jitter_ticks", jitter_ticks, 0.0, 1e6)
        self.loss = _number("link.loss", loss, 0.0, 1.0, high_open=True)
        self.dt = _number("link.dt", dt, 1e-6, 1.0)
        self._rng = np.random.default_rng(seed)
        self._draws: list[tuple[int, bool]] = []
        self._tick = -1
        self._seq = -1
        # (arrival tick, sequence number, sender's tick, packet)
        self._in_flight: list[tuple[int, int, int, P]] = []
        self._latest: P | None = None
        self._latest_seq = -1
        self._cut = False
        self._out_until = -1  # the last tick of an outage (``outage``)
        self.stats = LinkStats()

    def _draw(self) -> tuple[int, bool]:
        """(delay in ticks, lost) of the next packet."""
        if not self._draws:
            jitter = np.zeros(_BLOCK)
            if self.jitter_ticks > 0:
                jitter = np.clip(self._rng.standard_normal(_BLOCK), -JITTER_CLIP, JITTER_CLIP)
                jitter *= self.jitter_ticks
            lost = self._rng.random(_BLOCK) < self.loss
            delays = np.maximum(0, np.rint(self.delay_ticks + jitter)).astype(int)
            self._draws = list(zip(delays.tolist()[::-1], lost.tolist()[::-1], strict=True))
        return self._draws.pop()

    def send(self, packet: P) -> None:
        """Send one packet (call once per tick), then deliver what has arrived by now."""
        self._tick += 1
        self._seq += 1
        delay, lost = self._draw()
        if not (lost or self._cut or self._tick <= self._out_until):
            heapq.heappush(self._in_flight, (self._tick + delay, self._seq, self._tick, packet))
        flight = self._in_flight
        while flight and flight[0][0] <= self._tick:
            arrival, seq, sent, arrived = heapq.heappop(flight)
            self.stats.arrived(seq, (arrival - sent) * self.dt)
            if seq > self._latest_seq:
                self._latest, self._latest_seq = arrived, seq

    def latest(self) -> P | None:
        """The newest packet that has arrived."""
        return self._latest

    @property
    def latest_seq(self) -> int:
        """Sequence number of ``latest()``, -1 before the first."""
        return self._latest_seq

    @property
    def sent_seq(self) -> int:
        """Sequence number of the last packet sent, -1 before the first: equal to
        ``latest_seq`` when the packet sent this tick has arrived already."""
        return self._seq

    def cut(self) -> None:
        """Lose everything in flight and stop delivering (a broken cable)."""
        self._in_flight.clear()
        self._cut = True

    def outage(self, ticks: int) -> None:
        """Lose everything in flight and every packet sent in the next ``ticks`` ticks,
        then deliver again (a cable pulled and plugged back in)."""
        self._in_flight.clear()
        self._out_until = self._tick + ticks


class DelayedReceiver:
    """The receiving end of a carrier that delivers at once (the lab's shared memory), with
    ``link``'s impairments emulated there: each tick the carrier's newest record is sent
    through one ``DelayedChannel`` direction (0 master → slave, 1 slave → master) and
    ``receive`` gives what it has delivered by now. A record that has not moved is sent
    again, as a sender that repeats itself: the arm loop counts its age by its ``tick``
    (``ArmLoop``), so a repeat is no news."""

    def __init__(self, link: LinkConfig, dt: float, direction: int) -> None:
        self.channel: DelayedChannel[np.ndarray] = link.channel(dt, direction)

    def receive(self, record: np.ndarray | None) -> np.ndarray | None:
        """What the emulated link has delivered by this tick of ``record`` (the carrier's
        newest, ``None`` before the first: nothing is sent then)."""
        if record is not None:
            self.channel.send(record.copy())
        return self.channel.latest()

    @property
    def stats(self) -> LinkStats:
        """What this end measured: delay, jitter, loss."""
        return self.channel.stats


def link_watchdog(watchdog_s: float, link: LinkConfig) -> float:
    """The watchdog age [s] for a link with ``link``'s impairments: the nominal
    ``watchdog_s`` counted from the worst delivered delay, since every packet is at least
    that old on arrival (capped at the 1 s a ``SafetyConfig`` allows)."""
    return min(1.0, watchdog_s + link.worst_delay_s)
