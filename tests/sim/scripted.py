"""A scripted slave motion for tests: straight Cartesian lines tracked by joint PD on IK."""

from __future__ import annotations

import numpy as np

from haptwin.control.arm.ik import solve_ik
from haptwin.control.arm.neutral import downward_rotation
from haptwin.sim.world import TwinWorld

# The paper's slave gains (§IV-A).
KP = np.array([240.0, 240.0, 240.0, 240.0, 100.0, 60.0, 20.0])
KD = np.array([20.0, 20.0, 20.0, 20.0, 12.0, 10.0, 6.0])


def move_peg_to(
    world: TwinWorld, target: np.ndarray, speed: float = 0.05, settle_s: float = 0.3
) -> None:
    """Drive the slave's peg tip straight to ``target`` [m] at ``speed`` [m/s], peg down."""
    arm = world.slave
    rotation = downward_rotation(arm.model)
    state = arm.read()
    start, q_ref = state.ee_position, state.q
    travel = int(np.linalg.norm(target - start) / speed * 1000)
    zero = np.zeros(7)
    for k in range(travel + int(settle_s * 1000)):
        if k % 10 == 0:
            alpha = min(1.0, k / max(travel, 1))
            q_ref = solve_ik(
                arm.model, start + alpha * (target - start), rotation, q_ref, tol=1e-10
            )
        state = arm.read()
        arm.write(KP * (q_ref - state.q) - KD * state.dq)
        world.master.write(zero)
        world.step()
