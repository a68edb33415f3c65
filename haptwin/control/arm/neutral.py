"""The neutral pose: the slave's peg upright in the start hole, just above its bottom."""

from __future__ import annotations

import numpy as np

from haptwin.control.arm.ik import solve_ik
from haptwin.control.model import ArmModel
from haptwin.task.layout import TaskLayout

#: Franka's "ready" pose [rad]: hand pointing down in front of the base.
READY_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
#: Height [m] of the peg tip above the start hole's bottom in the neutral pose.
NEUTRAL_TIP_LIFT = 0.002


def downward_rotation(model: ArmModel) -> np.ndarray:
    """End-effector orientation of the ready pose (z down), the peg's working orientation."""
    return model.ee_pose(READY_Q)[1]


def neutral_q(layout: TaskLayout, model: ArmModel) -> np.ndarray:
    """Joint angles [rad], (7,), with the peg tip centred in the start hole.

    ``model`` must have its end-effector frame at the peg tip.
    """
    hole = layout.start_hole
    target = layout.at(hole.xy, hole.bottom_z + NEUTRAL_TIP_LIFT)
    return solve_ik(
        model,
        target,
        downward_rotation(model),
        READY_Q,
        posture=preferred_posture(target),
        max_iters=3000,
    )


def preferred_posture(target: np.ndarray) -> np.ndarray:
    """Joint angles [rad], (7,), the redundant arm should stay near when reaching ``target``.

    Joint 1 faces the target, joint 3 stays centred and joint 2 leans forward, away from
    the shoulder singularity (joints 1 and 3 aligned at q2 = 0).
    """
    yaw = float(np.arctan2(target[1], target[0]))
    return np.array([yaw, 0.8, 0.0, -2.0, 0.0, 2.5, np.pi / 4 + yaw])
