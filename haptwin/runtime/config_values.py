"""Typed reading of config file values: each refusal names the key and what is allowed.

TOML hands over ``bool``, ``int``, ``float``, ``str``, lists and tables; a config value
must be the right one of these before any dataclass sees it, so that ``coupling = 5``,
``rate_max = "fast"``, ``watchdog_s = true`` or a nested array is a ``ConfigError``
naming the key and its allowed range, never a traceback.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from haptwin.errors import ConfigError
from haptwin.ranges import Range


def table(where: str, value: object) -> dict:
    """``value`` if it is a TOML table."""
    if not isinstance(value, dict):
        raise ConfigError(where, f"must be a table ([{where}] or {{ ... }}), got {value!r}")
    return value


def is_number(value: object) -> bool:
    """Whether ``value`` is a real, finite number (``true``/``false`` are not numbers)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _range(low: float, high: float, low_open: bool, unit: str) -> str:
    unit = f" {unit}" if unit else ""
    return f"{'(' if low_open else '['}{low:g}, {high:g}]{unit}"


def _in(allowed: Range) -> str:
    """`` in [low, high]``, or nothing for a range without bounds."""
    return "" if math.isinf(allowed.low) and math.isinf(allowed.high) else f" in {allowed}"


def within(where: str, value: object, allowed: Range) -> float:
    """``value`` as a float if it is a finite number in ``allowed`` (the range the API's
    schemas use too); NaN and inf are "not a finite number"."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(where, f"must be a finite number{_in(allowed)}, got {value!r}")
    if value not in allowed:
        raise ConfigError(where, f"must be a number{_in(allowed)}, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def number(
    where: str, value: object, low: float, high: float, *, low_open: bool = False, unit: str = ""
) -> float:
    """``value`` as a float if it is a finite number in [low, high] (``(low, high]`` with
    ``low_open``)."""
    return within(where, value, Range(low, high, low_open, unit))


def integer(where: str, value: object, low: int, high: int) -> int:
    """``value`` if it is an integer in [low, high]."""
    if not (isinstance(value, int) and not isinstance(value, bool) and low <= value <= high):
        raise ConfigError(where, f"must be an integer in [{low}, {high}], got {value!r}")
    return value


def boolean(where: str, value: object) -> bool:
    """``value`` if it is ``true`` or ``false``."""
    if not isinstance(value, bool):
        raise ConfigError(where, f"must be true or false, got {value!r}")
    return value


def string(where: str, value: object, choices: Sequence[str] | None = None) -> str:
    """``value`` if it is a non-empty string (one of ``choices`` if given)."""
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(where, f"must be a non-empty string, got {value!r}")
    if choices is not None and value not in choices:
        raise ConfigError(where, f"must be one of {sorted(choices)}, got {value!r}")
    return value


def numbers(
    where: str,
    value: object,
    n: int,
    low: float | Sequence[float],
    high: float | Sequence[float],
    *,
    low_open: bool = False,
    unit: str = "",
) -> tuple[float, ...]:
    """``value`` as ``n`` floats if it is a flat array of ``n`` finite numbers, element i in
    [low_i, high_i] (bounds may be one number for all)."""
    lows = [float(low)] * n if isinstance(low, int | float) else list(low)
    highs = [float(high)] * n if isinstance(high, int | float) else list(high)
    if len(set(lows)) == 1 and len(set(highs)) == 1:
        allowed = f"{n} numbers, each in {_range(lows[0], highs[0], low_open, unit)}"
    else:
        bounds = ", ".join(_range(a, b, low_open, "") for a, b in zip(lows, highs, strict=True))
        allowed = f"{n} numbers in {bounds}{f' {unit}' if unit else ''}"
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ConfigError(where, f"must be an array of {allowed}; got {value!r}")
    for i, (v, a, b) in enumerate(zip(value, lows, highs, strict=True)):
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(
                where, f"element {i} is {v!r}: must be a finite number (an array of {allowed})"
            )
        inside = is_number(v) and (v > a if low_open else v >= a) and v <= b
        if not inside:
            raise ConfigError(where, f"must be an array of {allowed}; element {i} is {v!r}")
    return tuple(float(v) for v in value)


def numbers_within(where: str, value: object, n: int, allowed: Range) -> tuple[float, ...]:
    """``value`` as ``n`` floats if it is a flat array of ``n`` numbers, each in ``allowed``."""
    return numbers(
        where, value, n, allowed.low, allowed.high, low_open=allowed.low_open, unit=allowed.unit
    )


def matrix(where: str, value: object, rows: int, cols: int) -> tuple[tuple[float, ...], ...]:
    """``value`` as a ``rows`` × ``cols`` tuple of finite floats."""
    if not isinstance(value, list | tuple) or len(value) != rows:
        raise ConfigError(where, f"must be {rows} arrays of {cols} finite numbers, got {value!r}")
    inf = math.inf
    return tuple(numbers(f"{where}[{i}]", r, cols, -inf, inf) for i, r in enumerate(value))
