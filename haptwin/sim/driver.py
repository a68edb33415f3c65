"""A simulated Franka arm under joint torque control, inside a ``TwinWorld``.

It behaves as Franka's torque interface does:

- commands exclude gravity; the robot adds g(q) from its own model and known payload;
- each command is clamped to 87/87/87/87/12/12/12 N·m and rate-limited to 1000 N·m/s;
- approaching a joint position limit, or exceeding a joint velocity limit, is a reflex:
  the brakes hold the arm, the error is reported and commands are ignored until
  ``recover()``; a non-finite command is refused the same way;
- ``tau_J`` is the link-side joint torque (MuJoCo torque sensor at each joint origin),
  with the sensor imperfections of ``TorqueSensorModel``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from haptwin.control.arm_state import ArmMode, ArmState
from haptwin.control.finite import all_finite
from haptwin.control.limits import TorqueLimits, clamp_and_rate_limit
from haptwin.control.model import ArmModel
from haptwin.control.urdf import ARM_JOINTS
from haptwin.errors import HaptwinError
from haptwin.sim.sensor import TorqueSensorModel

if TYPE_CHECKING:
    from haptwin.sim.world import TwinWorld

JOINT_POSITION_LIMITS_VIOLATION = "joint_position_limits_violation"
JOINT_VELOCITY_VIOLATION = "joint_velocity_violation"
COMMAND_NOT_FINITE = "command_not_finite"


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is an arithmetic progression, else unchanged."""
    steps = np.diff(index)
    if len(index) > 1 and steps[0] > 0 and np.all(steps == steps[0]):
        return slice(int(index[0]), int(index[-1]) + 1, int(steps[0]))
    return index


class CommandShapeError(HaptwinError, ValueError):
    """A torque command was not seven numbers."""


class SimulatedFranka:
    """One arm of a ``TwinWorld``; implements ``control.drivers.ArmDriver``.

    Do not construct directly: ``TwinWorld`` makes ``world.master`` and ``world.slave``.
    """

    def __init__(
        self,
        world: TwinWorld,
        name: str,
        model: ArmModel,
        sensor: TorqueSensorModel,
        limits: TorqueLimits,
        base_position: np.ndarray,
        reflex_margin: float,
    ) -> None:
        self.name = name
        self.model = model
        self.limits = limits
        self._world = world
        self._tau_max = limits.tau_max_array
        self._tau_min = limits.tau_min_array
        self._max_step = limits.max_step(world.timestep)
        self._sensor = sensor
        self._base = np.asarray(base_position, dtype=float)
        # Plain floats: the reflex screen runs every tick, and on seven numbers a Python
        # loop costs less than numpy's calls.
        self._trips = list(
            zip(
                (model.q_lower + reflex_margin).tolist(),
                (model.q_upper - reflex_margin).tolist(),
                strict=True,
            )
        )
        self._dq_limit = model.dq_limit.tolist()
        m = world.model
        joint_ids = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_{j}") for j in ARM_JOINTS
        ]
        self.qpos_index = np.array([m.jnt_qposadr[j] for j in joint_ids])
        self.dof_index = np.array([m.jnt_dofadr[j] for j in joint_ids])
        self.actuator_index = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{name}_motor{i}")
                for i in range(1, 8)
            ]
        )
        sensor_ids = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"{name}_tau_J{i}")
            for i in range(1, 8)
        ]
        # Torque sensors report (x, y, z) in the site frame; the joint axis is z.
        self.sensor_index = np.array([m.sensor_adr[s] + 2 for s in sensor_ids])
        # Contiguous (or evenly strided) index sets as slices: views, not copies.
        self.qpos_index = _as_slice(self.qpos_index)
        self.dof_index = _as_slice(self.dof_index)
        self.actuator_index = _as_slice(self.actuator_index)
        self.sensor_index = _as_slice(self.sensor_index)
        self._command = np.zeros(7)
        self._applied = np.zeros(7)
        self._tau_J = np.zeros(7)
        self._errors: list[str] = []
        self._error_names: tuple[str, ...] = ()
        self._held_q: np.ndarray | None = None

    # -- ArmDriver ---------------------------------------------------------------------

    def read(self) -> ArmState:
        """The state after the latest world step (``tau_J`` measured during that step)."""
        d = self._world.data
        q = d.qpos[self.qpos_index].copy()
        position, rotation = self.model.ee_pose(q)
        return ArmState(
            time=float(d.time),
            q=q,
            dq=d.qvel[self.dof_index].copy(),
            tau_J=self._tau_J,  # replaced, never written in place, after each step
            tau_J_d=self._applied,  # likewise
            ee_position=position,
            ee_rotation=rotation,
            mode=ArmMode.REFLEX if self._held_q is not None else ArmMode.MOVE,
            errors=self._error_names,
        )

    def write(self, tau: np.ndarray) -> None:
        """Command joint torques [N·m], (7,), gravity excluded, applied from the next step."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (7,):
            raise CommandShapeError(
                f"{self.name}: torque command must have shape (7,), got {tau.shape}"
            )
        if not all_finite(tau):
            self._reflex(COMMAND_NOT_FINITE)
            return
        self._command[:] = tau

    def recover(self) -> None:
        """Release the brakes and clear errors; the command restarts from zero torque."""
        self._errors.clear()
        self._error_names = ()
        self._held_q = None
        self._command[:] = 0.0
        self._applied = np.zeros(7)

    # -- called by TwinWorld around each physics step ----------------------------------

    def _actuate(self) -> None:
        d = self._world.data
        q = d.qpos[self.qpos_index]
        if self._held_q is None:
            self._applied = clamp_and_rate_limit(
                self._command, self._applied, self._tau_max, self._max_step, self._tau_min
            )
        d.ctrl[self.actuator_index] = self._applied + self.model.gravity_view(q)

    def _after_step(self) -> None:
        d = self._world.data
        if self._held_q is not None:
            d.qpos[self.qpos_index] = self._held_q
            d.qvel[self.dof_index] = 0.0
        q = d.qpos[self.qpos_index]
        self._tau_J = self._sensor.measure(d.sensordata[self.sensor_index], q)
        if self._held_q is None:
            self._check_reflexes(q, d.qvel[self.dof_index])

    def _check_reflexes(self, q: np.ndarray, dq: np.ndarray) -> None:
        # Runs every tick for both arms: a joint at or past its trip point moving further
        # out, else any joint faster than its limit.
        dqs = dq.tolist()
        for qi, dqi, (low, high) in zip(q.tolist(), dqs, self._trips, strict=True):
            if (qi <= low and dqi < 0.0) or (qi >= high and dqi > 0.0):
                self._reflex(JOINT_POSITION_LIMITS_VIOLATION)
                return
        for dqi, limit in zip(dqs, self._dq_limit, strict=True):
            if abs(dqi) > limit:
                self._reflex(JOINT_VELOCITY_VIOLATION)
                return

    def _reflex(self, error: str) -> None:
        if error not in self._errors:
            self._errors.append(error)
            self._error_names = tuple(self._errors)
        if self._held_q is None:
            d = self._world.data
            self._held_q = d.qpos[self.qpos_index].copy()
            d.qvel[self.dof_index] = 0.0
        self._command[:] = 0.0
        self._applied = np.zeros(7)

    def apply_external(self, tau: np.ndarray) -> None:
        """Joint torques [N·m], (7,), from outside the robot, e.g. an operator's hand
        ``J_mᵀ f_h``; they act from the next step until changed (``reset`` clears them).

        Like any external load they reach ``tau_J`` only through the motion and the
        motor torque that resists them, as on a real arm.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (7,) or not all_finite(tau):
            raise CommandShapeError(f"{self.name}: external torque must be 7 finite numbers")
        self._world.data.qfrc_applied[self.dof_index] = tau

    def base_to_world(self, p: np.ndarray) -> np.ndarray:
        """A base-frame point [m], (3,), in world coordinates (bases are upright)."""
        return np.asarray(p) + self._base

    def world_to_base(self, p: np.ndarray) -> np.ndarray:
        """A world point [m], (3,), in this arm's base frame."""
        return np.asarray(p) - self._base
