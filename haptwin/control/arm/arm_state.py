"""What a driver reports of one arm each tick (the subset of Franka's ``RobotState`` we use)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np


class ArmMode(enum.StrEnum):
    """Franka robot modes haptwin distinguishes."""

    #: Torque control is active; commands are applied.
    MOVE = "move"
    #: A reflex stopped the arm: brakes hold it, commands are ignored until ``recover()``.
    REFLEX = "reflex"
    #: No motion or control running (libfranka ``RobotMode``; a lab's simulated arm
    #: outside torque control, ``sim.lab_arm``).
    IDLE = "idle"
    #: Hand guiding (the pilot's enabling button is pressed).
    GUIDING = "guiding"
    #: The user stop (external activation device) is pressed.
    USER_STOPPED = "user_stopped"
    #: ``automaticErrorRecovery`` is running.
    RECOVERY = "recovery"
    #: Any other robot mode (e.g. brakes locked, no power).
    OTHER = "other"


@dataclass(frozen=True, slots=True)
class ArmState:
    """One arm at one instant.

    Attributes:
        time: driver time [s].
        q: joint angles [rad], (7,). dq: joint velocities [rad/s], (7,).
        tau_J: measured link-side joint torques [N·m], (7,); include gravity.
        tau_J_d: torque command applied by the robot this tick, gravity excluded,
            after its clamp and rate limit [N·m], (7,).
        ee_position: end-effector position in the arm's base frame [m], (3,).
        ee_rotation: end-effector orientation in the arm's base frame, (3, 3).
        mode: ``ArmMode``.
        errors: names of the active errors (libfranka spelling where one exists), empty
            when none.
        command_success_rate: share of the last 100 commands the robot received in time
            (libfranka ``control_command_success_rate``); 1 for simulated arms.
    """

    time: float
    q: np.ndarray
    dq: np.ndarray
    tau_J: np.ndarray
    tau_J_d: np.ndarray
    ee_position: np.ndarray
    ee_rotation: np.ndarray
    mode: ArmMode = ArmMode.MOVE
    errors: tuple[str, ...] = ()
    command_success_rate: float = 1.0

    @property
    def ok(self) -> bool:
        """True when the arm accepts commands."""
        return self.mode is ArmMode.MOVE and not self.errors
