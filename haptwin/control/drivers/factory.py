"""The driver for a lab arm, by robot type (imports the robot's library only when asked)."""

from __future__ import annotations

from haptwin.control.lab_config import ArmSpec
from haptwin.control.model import ArmModel


def make_driver(name: str, arm: ArmSpec, model: ArmModel, allow_no_rt: bool = False):
    """Connect to ``arm`` and return its driver (``Fr3Driver`` or ``PandaDriver``);
    ``allow_no_rt``: without libfranka's real-time enforcement (``drivers.realtime_mode``).

    Raises ``DriverError`` with a message that says what to do when the library is
    missing or the robot cannot be reached or does not speak the library's version.
    """
    if arm.robot == "fr3":
        from haptwin.control.drivers.fr3 import Fr3Driver

        return Fr3Driver(name, arm.address, model, allow_no_rt=allow_no_rt)
    from haptwin.control.drivers.panda import PandaDriver

    return PandaDriver(name, arm.address, model, allow_no_rt=allow_no_rt)
