"""The allowed range of a configurable number, stated once.

A ``Range`` is the single source of a setting's bounds: the dataclass that holds the
setting checks it, the config file reader (``runtime.config_values``) refuses a value
outside it naming the key, and the API's request schemas (``server.schemas``) turn it
into their pydantic bounds, so a value the file refuses is refused by the API too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from haptwin.errors import ConfigError


@dataclass(frozen=True)
class Range:
    """A closed interval [low, high], or (low, high] with ``low_open``, in ``unit``."""

    low: float
    high: float
    low_open: bool = False
    unit: str = ""

    def __contains__(self, value: object) -> bool:
        """Whether ``value`` is a finite real number in the range (``True`` is not a number)."""
        if not isinstance(value, int | float) or isinstance(value, bool):
            return False
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}]{unit}"

    def pydantic(self) -> dict[str, float]:
        """The bounds as pydantic ``Field`` arguments (``ge``/``gt`` and ``le``)."""
        return {"gt" if self.low_open else "ge": self.low, "le": self.high}


def require_finite(name: str, *values: object) -> None:
    """``ConfigError`` on ``name`` unless every value is a finite int or float (not a bool)."""
    for v in values:
        if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)):
            raise ConfigError(name, f"must be a finite number, got {v!r}")
