"""The driver for a lab arm, by robot type (imports the robot's library only when asked)."""

from __future__ import annotations

from typing import Any

from haptwin.control.lab_config import ArmSpec
from haptwin.control.model import ArmModel


def make_driver(
    name: str, arm: ArmSpec, model: ArmModel, allow_no_rt: bool = False, sim: Any = None
):
    """Connect to ``arm`` and return its driver (``Fr3Driver``, ``PandaDriver``, or for
    ``robot = "sim"`` a ``sim.lab_arm.SimulatedLabArm`` in a world of ``sim``, a
    ``SimConfig``: the default one when ``None``); ``allow_no_rt``: without libfranka's
    real-time enforcement (``drivers.realtime_mode``).

    Raises ``DriverError`` with a message that says what to do when the library is
    missing or the robot cannot be reached or does not speak the library's version.
    """
    if arm.simulated:
        from haptwin.sim.lab_arm import SimulatedLabArm
        from haptwin.sim.world import SimConfig

        return SimulatedLabArm(name, model, sim or SimConfig())
    if arm.robot == "fr3":
        from haptwin.control.drivers.fr3 import Fr3Driver

        return Fr3Driver(name, arm.address, model, allow_no_rt=allow_no_rt)
    from haptwin.control.drivers.panda import PandaDriver

    return PandaDriver(name, arm.address, model, allow_no_rt=allow_no_rt)
