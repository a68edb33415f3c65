"""Arm drivers: the one interface the control loop uses for every arm, real or simulated."""

from haptwin.control.drivers.base import ArmDriver

__all__ = ["ArmDriver"]
