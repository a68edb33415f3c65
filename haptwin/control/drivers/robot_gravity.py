"""Gravity from the robot's own model, or from ours where the lab file says so.

A real Franka computes g(q) with its own identified model and the payload it was told;
that is the gravity it adds to our commands, so τ_J − g(q) (the external torque,
``model.ArmModel.external_torque``) is best formed with it. Start-up compares the two
once at the pose the arm stands in (``choose_gravity``): with the lab file's default,
``gravity = "check"``, a difference above ``GRAVITY_AGREEMENT_NM`` on any joint refuses
the start and names the joint and both values, since a wrong model makes the person at
the master hold up (or be pushed by) the difference. The file's ``gravity = "robot"``
or ``"haptwin"`` names the model to use instead (a simulator whose model answers all
zeros, as franky-sim's does, needs ``"haptwin"``); no model is ever switched silently.
"""

from __future__ import annotations

import numpy as np

from haptwin.control.drivers.errors import DriverError
from haptwin.control.model import ArmModel

#: Largest |g_robot − g_ours| [N·m] on any joint at which ``gravity = "check"`` starts.
GRAVITY_AGREEMENT_NM = 0.5


def gravity_agrees(robot_g: np.ndarray, our_g: np.ndarray) -> tuple[bool, float]:
    """(agree, max |difference| [N·m]) of the robot's g(q), (7,), against ours: agree
    when the robot's is finite and within ``GRAVITY_AGREEMENT_NM`` on every joint."""
    diff = np.abs(np.asarray(robot_g, dtype=float) - np.asarray(our_g, dtype=float))
    finite = bool(np.all(np.isfinite(diff)))
    worst = float(np.max(diff)) if finite else float("inf")
    return finite and worst <= GRAVITY_AGREEMENT_NM, worst


def choose_gravity(name: str, source: str, robot_g: np.ndarray, our_g: np.ndarray) -> bool:
    """Whether the arm ``name`` uses the robot's gravity, as the lab file's ``source``
    (``lab_config.GRAVITY_SOURCES``) says; ``robot_g`` and ``our_g`` [N·m], (7,), at the
    same pose.

    Raises ``DriverError`` naming the first joint beyond ``GRAVITY_AGREEMENT_NM`` and both
    values when ``source`` is ``"check"`` and the models disagree, or when ``"robot"`` is
    named and the robot's is not finite."""
    robot_g = np.asarray(robot_g, dtype=float)
    our_g = np.asarray(our_g, dtype=float)
    if source == "haptwin":
        return False
    if not np.all(np.isfinite(robot_g)):
        raise DriverError(f"{name}: the robot's gravity model answers {robot_g.tolist()}")
    if source == "robot":
        return True
    agree, _ = gravity_agrees(robot_g, our_g)
    if agree:
        return True
    j = int(np.argmax(np.abs(robot_g - our_g)))
    raise DriverError(
        f"{name}: the robot's gravity and haptwin's disagree on joint {j + 1}: robot "
        f"{robot_g[j]:.3f} N·m, haptwin {our_g[j]:.3f} N·m (more than "
        f"{GRAVITY_AGREEMENT_NM} N·m apart). Check the end effector and payload set in Desk "
        f'and the lab\'s [payload]; or name the model to use: [{name}] gravity = "robot" '
        'or "haptwin"'
    )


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

    def gravity_view(self, q: np.ndarray) -> np.ndarray:
        """``gravity(q)``, not to be written to (as ``ArmModel.gravity_view``)."""
        if self.use_robot and q is self._q:
            return self._g
        return self._model.gravity_view(q)

    def external_torque(self, q: np.ndarray, tau_J: np.ndarray) -> np.ndarray:
        """τ_J − g(q) [N·m], (7,), with the g(q) ``gravity`` answers."""
        return tau_J - self.gravity_view(q)
