"""Errors of the real-arm drivers, with messages that say what to do."""

from __future__ import annotations

from haptwin.errors import HaptwinError


class DriverError(HaptwinError):
    """A real arm could not be reached, checked or configured; the message says why."""


def connect_message(name: str, robot: str, address: str, exc: BaseException) -> str:
    """What to tell the operator when connecting to ``address`` failed with ``exc``."""
    text = (str(exc) or type(exc).__name__).rstrip(". ")
    hint = ""
    lowered = text.lower()
    # libfranka 0.9.2 facing a newer robot protocol fails on the state's size.
    if "version" in lowered or "incompatible" in lowered or "object size" in lowered:
        hint = (
            " The robot and the library speak different libfranka protocol versions: an FR3"
            ' needs robot = "fr3" (pylibfranka, libfranka >= 0.16, matching the robot\'s'
            ' system version); a Panda (system 4.x) needs robot = "panda" (panda-python,'
            " libfranka 0.9.2)."
        )
    elif "connect" in lowered or "timeout" in lowered or "network" in lowered:
        hint = (
            f" Check that {address} is the robot's FCI address, that the FCI is activated"
            " in Desk and the brakes are open."
        )
    return f"{name}: could not connect to the {robot} at {address}: {text}.{hint}"
