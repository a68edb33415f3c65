"""A scripted hand on the master arm, for protocol tests against franky-sim.

franky-sim has nobody to hold the master. A test that gives the lab's supervisor an
``ArmWraps`` with a ``HandScript`` (``tests.helpers.arm_wraps``) has the master's arm
process wrap its driver in a ``ScriptedHandDriver``: each tick it adds to the command the
torque of a hand pulling the end effector along a path, and removes it again from the
robot's echo of the command (``tau_J_d``), so that the loop sees an arm pushed by a hand
it did not command. The product has no way to name it: only a test's Python can.

The hand is a Cartesian spring-damper on the end effector (the peg tip), mapped by the
transpose of the Jacobian as the paper maps its fixture forces (eq. 1):

.. math:: \\tau_h = J^T(q) \\begin{bmatrix} K (x_d - x) - D \\dot x \\\\
          K_r e_R - D_r \\omega \\end{bmatrix} - d\\,\\dot q,

each joint clamped to ``max_tau`` and changed by at most ``slew`` per tick. When a trial
is armed the target ``x_d`` follows a minimum-jerk path from the end effector's position
through ``waypoints`` (slave base frame [m]), ``segment_s`` per segment; when the trial
ends it goes back the same way and holds there, or at ``home`` when the script names one
(so that a hand held short of its start by the arm does not start the next trial higher).
While the arm is not coupled, or holds a latched stop, the hand lets go (its torque slews
to zero).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.arm_watch import ECHO_TOLERANCE_NM
from haptwin.control.ipc.layout import TrialState
from haptwin.control.laws.min_jerk import min_jerk_progress
from haptwin.errors import ConfigError
from haptwin.runtime.arm_process import LoopView

#: The name its refusals give.
NAME = "hand script"

_LIVE = (TrialState.ARMED, TrialState.RUNNING)


@dataclass(frozen=True)
class HandScript:
    """What the scripted hand does.

    Attributes:
        waypoints: targets [m] in the arm's base frame, ((3,), ...), at least one.
        segment_s: duration [s] of each segment of the path.
        stiffness, damping: translational spring [N/m] and damper [N·s/m].
        rot_stiffness, rot_damping: rotational spring [N·m/rad] and damper [N·m·s/rad].
        joint_damping: damping on every joint [N·m·s/rad] (the redundant motion).
        max_tau: largest hand torque on any joint [N·m].
        slew: largest change of the hand torque per tick [N·m].
        home: where the way back ends [m], (3,); ``None``: where the trial's path began.
    """

    waypoints: tuple[tuple[float, float, float], ...]
    segment_s: float = 3.0
    stiffness: float = 600.0
    damping: float = 60.0
    rot_stiffness: float = 30.0
    rot_damping: float = 3.0
    joint_damping: float = 0.5
    max_tau: float = 10.0
    slew: float = 0.2
    home: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        points = tuple(tuple(float(v) for v in p) for p in self.waypoints)
        if not points or any(len(p) != 3 or not all(map(math.isfinite, p)) for p in points):
            raise ConfigError(f"{NAME}.waypoints", "must be one or more finite (x, y, z) [m]")
        object.__setattr__(self, "waypoints", points)
        if self.home is not None:
            home = tuple(float(v) for v in self.home)
            if len(home) != 3 or not all(map(math.isfinite, home)):
                raise ConfigError(f"{NAME}.home", "must be one finite (x, y, z) [m]")
            object.__setattr__(self, "home", home)
        for f in dataclasses.fields(self):
            if f.name in ("waypoints", "home"):
                continue
            value = float(getattr(self, f.name))
            if not (math.isfinite(value) and value >= 0.0) or (
                f.name in ("segment_s", "max_tau", "slew") and value == 0.0
            ):
                raise ConfigError(f"{NAME}.{f.name}", f"must be a positive number, got {value!r}")
        if self.max_tau > 12.0 or self.slew > 0.5:
            raise ConfigError(NAME, "a test hand pushes at most 12 N·m, 0.5 N·m per tick")


class ScriptedHandDriver:
    """A driver that adds the scripted hand's torque to every command (see the module).

    Args:
        driver: the arm's driver; every other attribute is passed through to it.
        script: the hand's script.
        view: the loop's trial state and whether it is coupled with nothing latched (the
            hand pushes only then).
    """

    def __init__(self, driver, script: HandScript, view: LoopView | None = None) -> None:
        self._driver = driver
        self.script = script
        self.view = view if view is not None else LoopView()
        self._path: list[np.ndarray] = []
        self._path_start = 0.0
        self._target: np.ndarray | None = None
        self._rotation: np.ndarray | None = None
        self._live = False
        self._tau = np.zeros(7)  # the hand torque of the next command
        #: (command written, hand torque in it) of the last two commands, newest last.
        self._written: list[tuple[np.ndarray, np.ndarray]] = []

    def __getattr__(self, name: str):
        return getattr(self._driver, name)

    def read(self) -> ArmState:
        """The robot's state, its command echo without the hand; the hand's next torque.

        The echo shows the last command written or, when that one arrived a state late,
        the one before: the hand torque removed is the one inside the command it shows.
        """
        state = self._driver.read()
        self._tau = self._next_torque(state)
        if self._written:
            hand = self._written[-1][1]
            for written, in_it in reversed(self._written):
                if np.allclose(state.tau_J_d, written, rtol=0.0, atol=ECHO_TOLERANCE_NM):
                    hand = in_it
                    break
            if np.any(hand):
                state = dataclasses.replace(state, tau_J_d=state.tau_J_d - hand)
        return state

    def write(self, tau: np.ndarray) -> None:
        """Command ``tau`` plus the hand's torque."""
        command = tau + self._tau
        self._driver.write(command)
        self._written = [*self._written[-1:], (command, self._tau.copy())]

    # -- the hand ---------------------------------------------------------------------

    def _next_torque(self, state: ArmState) -> np.ndarray:
        s = self.script
        live = self.view.trial() in _LIVE
        if live and not self._live:  # armed: along the path
            self._begin(state, [state.ee_position.copy(), *map(np.array, s.waypoints)])
            self._rotation = state.ee_rotation.copy()
        elif self._live and not live and self._path:  # ended: back the same way
            back = [self._target.copy(), *reversed(self._path[:-1])]
            if s.home is not None:
                back[-1] = np.array(s.home)
            self._begin(state, back)
        self._live = live
        wanted = np.zeros(7)
        if self.view.coupled() and self._path:
            wanted = self._spring(state)
        step = np.clip(wanted - self._tau, -s.slew, s.slew)
        return np.clip(self._tau + step, -s.max_tau, s.max_tau)

    def _begin(self, state: ArmState, path: list[np.ndarray]) -> None:
        self._path = path
        self._path_start = state.time

    def _spring(self, state: ArmState) -> np.ndarray:
        s = self.script
        segments = len(self._path) - 1
        progress = (state.time - self._path_start) / s.segment_s
        i = min(int(progress), segments - 1) if segments else 0
        if segments:
            a, b = self._path[i], self._path[i + 1]
            self._target = a + (b - a) * min_jerk_progress(progress - i)[0]
        else:
            self._target = self._path[0]
        model = self._driver.model
        jac = model.jacobian(state.q)
        twist = jac @ state.dq
        rot, rot_d = state.ee_rotation, self._rotation
        e_rot = 0.5 * sum(np.cross(rot[:, k], rot_d[:, k]) for k in range(3))
        wrench = np.concatenate(
            (
                s.stiffness * (self._target - state.ee_position) - s.damping * twist[:3],
                s.rot_stiffness * e_rot - s.rot_damping * twist[3:],
            )
        )
        return jac.T @ wrench - s.joint_damping * state.dq
