"""The arm driver interface, shaped after libfranka's torque control loop."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from haptwin.control.arm_state import ArmState
from haptwin.control.model import ArmModel


@runtime_checkable
class ArmDriver(Protocol):
    """One arm under joint torque control.

    Commands follow Franka's convention: they exclude gravity, which the robot adds
    from its own model of itself and its payload. The robot clamps each command to its
    torque limits and rate-limits it to 1000 N·m/s.
    """

    #: ``"master"`` or ``"slave"``.
    name: str
    #: The robot's own model (gravity, kinematics) including its configured payload.
    model: ArmModel

    def read(self) -> ArmState:
        """The arm's latest state."""
        ...

    def write(self, tau: np.ndarray) -> None:
        """Command joint torques [N·m], (7,), gravity excluded, for the next tick."""
        ...

    def recover(self) -> None:
        """Clear reflex errors and resume torque control (libfranka ``automaticErrorRecovery``)."""
        ...
