"""Pinocchio model of one arm: a Panda (7 DoF, fingers locked, optional payload) or
another 7-joint arm of ``control.urdf`` (the xArm7, a slave of other kinematics).

Built from example-robot-data's URDF (``control.urdf``); nothing kinematic is copied by
hand. All quantities are expressed in the arm's base frame (``panda_link0`` on a Panda,
which is where a Franka reports ``O_T_EE``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from haptwin.control.payload import Payload
from haptwin.control.urdf import PANDA, RobotDescription
from haptwin.errors import ConfigError

EE_FRAME = "ee"


def _finger_reference(
    full: pin.Model, locked: tuple[str, ...], finger_opening: float
) -> np.ndarray:
    q_ref = pin.neutral(full)
    for name in locked:
        q_ref[full.joints[full.getJointId(name)].idx_q] = finger_opening
    return q_ref


class ArmModel:
    """Rigid-body model of a 7-DoF arm with its tool, as the control loop sees it: a Panda
    with its hand unless ``robot`` names another.

    Args:
        payload: body fixed to the hand (the peg), or ``None``.
        tool_offset: distance [m] from the TCP, along the TCP z axis, of the end-effector
            frame ``ee``. Master and slave use the same offset so that equal joint
            angles give equal end-effector poses.
        finger_opening: position [m] at which each finger joint is locked (0 to 0.04).
        armature: reflected rotor inertia of each joint [kg·m²], added to M(q).
        robot: the arm's description (``control.urdf``): ``PANDA`` or ``XARM7``.
    """

    dof = 7

    def __init__(
        self,
        payload: Payload | None = None,
        tool_offset: float = 0.0,
        finger_opening: float = 0.0,
        armature: float = 0.0,
        robot: RobotDescription = PANDA,
    ) -> None:
        if not 0.0 <= finger_opening <= 0.04:
            raise ConfigError("finger_opening", f"must lie in [0, 0.04] m, got {finger_opening}")
        if not np.isfinite(tool_offset):
            raise ConfigError("tool_offset", f"must be finite, got {tool_offset}")
        if robot.dof != self.dof:
            raise ConfigError("robot", f"{robot.name} has {robot.dof} joints; haptwin needs 7")
        full = pin.buildModelFromUrdf(str(robot.path()))
        locked = [full.getJointId(name) for name in robot.locked_joints]
        reference = _finger_reference(full, robot.locked_joints, finger_opening)
        model = pin.buildReducedModel(full, locked, reference)
        if [model.names[i] for i in range(1, model.njoints)] != list(robot.arm_joints):
            raise ConfigError("urdf", f"unexpected joints {list(model.names)}")

        self.robot = robot
        tcp_id = model.getFrameId(robot.tcp_frame)
        tcp = model.frames[tcp_id]
        ee_placement = tcp.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, tool_offset]))
        self.ee_frame_id = model.addFrame(
            pin.Frame(EE_FRAME, tcp.parentJoint, tcp_id, ee_placement, pin.FrameType.OP_FRAME)
        )
        self.payload = payload
        if payload is not None:
            flange = model.getJointId(robot.flange_joint)
            if tcp.parentJoint != flange:
                raise ConfigError("urdf", "the TCP frame does not ride on joint 7")
            inertia = pin.Inertia(payload.mass, np.asarray(payload.com), payload.inertia_matrix)
            model.appendBodyToJoint(flange, inertia, tcp.placement)

        model.armature[:] = armature
        self._frame_ids: dict[str, int] = {}
        self._gravity_key = b""
        self._gravity = np.zeros(self.dof)
        self.model = model
        self.data = model.createData()
        self.tool_offset = float(tool_offset)
        self.finger_opening = float(finger_opening)
        #: Joint position limits [rad], (7,).
        self.q_lower = model.lowerPositionLimit.copy()
        self.q_upper = model.upperPositionLimit.copy()
        #: Joint velocity limits [rad/s], (7,).
        self.dq_limit = model.velocityLimit.copy()
        #: Joint torque limits [N·m], (7,).
        self.tau_limit = model.effortLimit.copy()

    @property
    def total_mass(self) -> float:
        """Mass of all moving links, hand and payload [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Joint torques g(q) [N·m], (7,), that hold the arm against gravity (eq. 2).

        The last result is kept: a tick asks for the same q's gravity several times
        (driver, sides, recorder).
        """
        return self.gravity_view(q).copy()

    def gravity_view(self, q: np.ndarray) -> np.ndarray:
        """``gravity(q)`` [N·m], (7,), as the kept read-only array itself (no copy): for
        the loop's own arithmetic, valid until a call with another q."""
        key = np.asarray(q, dtype=float).tobytes()
        if key != self._gravity_key:
            self._gravity = pin.computeGeneralizedGravity(self.model, self.data, q).copy()
            self._gravity.setflags(write=False)
            self._gravity_key = key
        return self._gravity

    def external_torque(self, q: np.ndarray, tau_J: np.ndarray) -> np.ndarray:
        """The external joint torque [N·m], (7,), a link-side torque sensor reading
        ``tau_J`` at joint angles ``q`` [rad] shows: the one place it is computed.

        .. math:: \\tau_{ext} = \\tau_J - g(q)

        (the slave's τ_s − g(q_s) of eq. 4's input, the push a person puts on an arm).
        A new array.
        """
        return tau_J - self.gravity_view(q)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) [kg·m²], (7, 7), symmetric (eq. 2)."""
        m = pin.crba(self.model, self.data, q)
        return np.triu(m) + np.triu(m, 1).T

    def ee_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position [m], (3,), and rotation, (3, 3), in the base frame."""
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, self.ee_frame_id)
        return placement.translation.copy(), placement.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """End-effector Jacobian (6, 7), rows [linear; angular], base-aligned axes.

        ``J @ dq`` is the end-effector's linear [m/s] and angular [rad/s] velocity in
        base-frame axes (pinocchio's LOCAL_WORLD_ALIGNED), so ``J.T @ [f; m]`` maps a
        base-frame wrench at the end effector to joint torques (eq. 1).
        """
        return pin.computeFrameJacobian(
            self.model, self.data, q, self.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()

    def frame_id(self, frame: str) -> int:
        """Pinocchio index of a named URDF frame (looked up once per name)."""
        index = self._frame_ids.get(frame)
        if index is None:
            index = self._frame_ids[frame] = self.model.getFrameId(frame)
        return index

    def ee_and_frame(self, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End-effector Jacobian (6, 7), a frame's Jacobian (6, 7) and its position [m],
        (3,), from one kinematics pass (cheaper than three separate calls)."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        frame_id = self.frame_id(frame)
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        return (
            pin.getFrameJacobian(m, d, self.ee_frame_id, world),
            pin.getFrameJacobian(m, d, frame_id, world),
            pin.updateFramePlacement(m, d, frame_id).translation.copy(),
        )

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Jacobian (6, 7) of a named URDF frame's origin, base-aligned axes (as ``jacobian``)."""
        return pin.computeFrameJacobian(
            self.model,
            self.data,
            q,
            self.frame_id(frame),
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        ).copy()

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Position [m], (3,), of a named URDF frame in the base frame (kinematics of the
        joints and of that one frame only)."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(
            self.model, self.data, self.frame_id(frame)
        ).translation.copy()
