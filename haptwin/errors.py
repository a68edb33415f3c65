"""Exception hierarchy: every error haptwin raises on purpose is a ``HaptwinError``."""

from __future__ import annotations

import enum
from typing import Any, Self, TypeVar

E = TypeVar("E", bound=enum.Enum)


class HaptwinError(Exception):
    """Root of haptwin's own errors."""


class ConfigError(HaptwinError, ValueError):
    """A configuration value is invalid; the message names the parameter and the value."""

    def __init__(self, parameter: str, message: str) -> None:
        self.parameter = parameter
        super().__init__(f"{parameter}: {message}")


def one_of(cls: type[E], value: object, parameter: str) -> E:
    """The member of the enum ``cls`` that is ``value`` or has it as its value;
    ``ConfigError`` on ``parameter``, listing the valid values, otherwise."""
    if isinstance(value, cls):
        return value
    try:
        return cls(value)
    except ValueError:
        valid = ", ".join(str(m.value) for m in cls)
        raise ConfigError(parameter, f"unknown {parameter} {value!r}; valid: {valid}") from None


class NamedChoice:
    """A mixin for an enum that configurations and requests name by value: ``parse``
    gives the member, or a ``ConfigError`` on the ``parameter`` the class was declared
    with (``class Condition(NamedChoice, enum.StrEnum, parameter="condition")``)."""

    _parameter = "value"

    def __init_subclass__(cls, parameter: str | None = None, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if parameter is not None:
            cls._parameter = parameter

    @classmethod
    def parse(cls, value: object) -> Self:
        """The member that is ``value`` or has it as its value; ``ConfigError`` listing
        the valid values otherwise."""
        return one_of(cls, value, cls._parameter)  # type: ignore[type-var]


class AssetError(HaptwinError, FileNotFoundError):
    """A robot description file (URDF, mesh) could not be found."""


class StateConflict(HaptwinError):
    """A request refused because of the state it meets, not for its form: a trial is armed
    or none runs, a name is taken, a block's TLX is not due, the autopilot holds the hand.
    The API answers 409; nothing changed. Subclasses say which part refused."""


class ConfigConflict(ConfigError, StateConflict):
    """A value refused for the state it meets rather than for itself (a study's name that
    is taken, a TLX whose block is not done); the message names the parameter."""
