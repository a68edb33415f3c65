"""The arm driver interface, shaped after libfranka's torque control loop."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.model import ArmModel


@runtime_checkable
class ArmDriver(Protocol):
    """One arm under joint torque control.

    Commands follow Franka's convention: they exclude gravity, which the robot adds
    from its own model of itself and its payload. The robot neither clamps nor
    rate-limits them: a command past its torque limits, or more than 1000 N·m/s away
    from the last command it received (which it reports as ``tau_J_d``), ends torque
    control with a reflex (``tau_J_range_violation``, ``controller_torque_discontinuity``).
    libfranka's own ``limitRate`` is off in haptwin's drivers; ``SafetyStage`` keeps
    every command within both, rate-limited from ``tau_J_d``. Where the robot's model
    gives the Coriolis torque, the driver adds it to each command, within the same limits,
    and reports ``tau_J_d`` less it (``drivers.coriolis``).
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
