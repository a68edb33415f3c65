"""Gravity from the robot's own model where it serves, from ours where it does not.

A real Franka computes g(q) with its own identified model and the payload it was told;
that is the gravity it adds to our commands, so τ_J − g(q) is best formed with it. A
robot (or a simulator of one) whose model answers implausibly, e.g. all zeros, is not
trusted: start-up compares the two once and ``ReportedGravity`` then uses ours.
"""

from __future__ import annotations

import numpy as np

from haptwin.control.model import ArmModel

#: Largest |g_robot − g_ours| [N·m] at which the robot's gravity counts as plausible.
#: Our Panda model and an FR3 differ by a few N·m at most on the shoulder joints.
GRAVITY_AGREEMENT_NM = 6.0


def gravity_agrees(robot_g: np.ndarray, our_g: np.ndarray) -> tuple[bool, float]:
    """(plausible, max |difference| [N·m]) of the robot's g(q), (7,), against ours."""
    diff = float(np.max(np.abs(np.asarray(robot_g) - np.asarray(our_g))))
    plausible = bool(np.all(np.isfinite(robot_g))) and diff <= GRAVITY_AGREEMENT_NM
    return plausible, diff


class ReportedGravity:
    """Our ``ArmModel`` whose ``gravity(q)`` returns the robot's g for the state read last.

    Everything else (Jacobian, end-effector pose, limits) is our model's. ``update`` is
    called by the driver with each state's q array and the robot's g for it; ``gravity``
    called with that same array answers the robot's value, with any other q ours.
    """

    def __init__(self, model: ArmModel) -> None:
        self._model = model
        self._q: np.ndarray | None = None
        self._g = np.zeros(7)
        #: True while the robot's gravity is used (set by the driver's start-up check).
        self.use_robot = False

    def __getattr__(self, name: str):
        return getattr(self._model, name)

    def update(self, q: np.ndarray, robot_g: np.ndarray) -> None:
        """The robot's gravity [N·m], (7,), at joint angles ``q`` (the state's own array)."""
        self._q = q
        self._g = robot_g

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) [N·m], (7,): the robot's when ``q`` is the last state's and it is trusted."""
        if self.use_robot and q is self._q:
            return self._g
        return self._model.gravity(q)
