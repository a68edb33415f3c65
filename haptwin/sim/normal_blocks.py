"""Standard normal draws taken from a generator a hundred ticks at a time."""

from __future__ import annotations

import numpy as np

#: Ticks of draws fetched per refill: a refill costs about 11 µs per 100 ticks. A
#: thousand at once (106 µs) fell on the same tick as both sensors' refills and made
#: the slowest ticks of a live loop.
BLOCK_TICKS = 100


class NormalBlocks:
    """``next()`` gives what ``rng.standard_normal(width)`` would, call after call.

    numpy's ``Generator`` fills an array element by element from the same stream, so
    one ``standard_normal((100, width))`` holds the next 100 per-call draws in order;
    a row of it costs a fraction of a call. Every consumer of ``rng`` must draw through
    one ``NormalBlocks`` (two hands sharing a generator share one), or the order changes.

    Args:
        rng: the generator, used by nothing else afterwards.
        width: draws per call.
    """

    def __init__(self, rng: np.random.Generator, width: int) -> None:
        self.rng = rng
        self.width = width
        self._block: list[list[float]] = []
        self._next = 0

    def next(self) -> list[float]:
        """The next ``width`` standard normal numbers, as floats."""
        if self._next == len(self._block):
            self._block = self.rng.standard_normal((BLOCK_TICKS, self.width)).tolist()
            self._next = 0
        row = self._block[self._next]
        self._next += 1
        return row
