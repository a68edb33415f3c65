"""Repulsive virtual fixtures around obstacles (§IV-B, eq. 1)."""

from __future__ import annotations

import math

import numpy as np


def repulsive_force(
    x_r: np.ndarray, obstacles: np.ndarray | list[list[float]], gain: float, distance: float
) -> np.ndarray:
    """Virtual force [N], (3,), on the slave's end effector away from nearby obstacles.

    .. math::

        f_v = k \\frac{\\sum_{i \\in A} P (x_r - o_i)}{\\| \\sum_{i \\in A} P (x_r - o_i) \\|},
        \\qquad A = \\{ i : \\|P (x_r - o_i)\\| < d \\}, \\qquad P = \\mathrm{diag}(1, 1, 0)

    Eq. 1 of the paper, with each obstacle a post standing on the table: the offset
    from o_i is taken from the obstacle's vertical axis through o_i, in the table plane
    (P drops its vertical part). Measured from the centre itself, a peg working below
    an obstacle's half height would be pushed down into the table, and one above it up.
    As in the paper the magnitude is the constant k whenever any obstacle's axis is
    within d, pointing away from the active obstacles, parallel to the table; it is
    zero when none is, and also where the active obstacles' pulls cancel exactly (no
    direction to push).

    Args:
        x_r: end-effector position [m], (3,), in the slave's base frame (z up).
        obstacles: obstacle centres o_i [m], (N, 3), same frame; N may be 0. A list of
            [x, y, z] lists (``ndarray.tolist()``, kept by the caller) saves a conversion.
        gain: k [N]. distance: d [m], from an obstacle's axis.
    """
    # A plain loop: a handful of obstacles costs less in Python floats than in numpy calls.
    x, y, _ = x_r.tolist()
    reach = distance * distance
    sx = sy = 0.0
    active = False
    if not isinstance(obstacles, list):
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3).tolist()
    for ox, oy, _oz in obstacles:
        dx, dy = x - ox, y - oy
        if dx * dx + dy * dy < reach:
            sx, sy = sx + dx, sy + dy
            active = True
    norm = math.sqrt(sx * sx + sy * sy)
    if not active or norm < 1e-9:
        return np.zeros(3)
    scale = gain / norm
    return np.array([sx * scale, sy * scale, 0.0])


def fixture_torque(jacobian: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Joint torques [N·m], (7,), rendering ``force`` [N], (3,), at the end effector (eq. 1).

    .. math:: \\tau_v = J^T f_v

    Args:
        jacobian: end-effector Jacobian (6, 7) or its linear rows (3, 7), base-aligned.
    """
    return jacobian[:3].T @ force
