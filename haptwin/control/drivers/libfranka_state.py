"""libfranka's ``RobotState`` as haptwin's ``ArmState``: shared by the FR3 and Panda drivers.

Both pylibfranka and panda-python expose libfranka's ``RobotState`` with the same field
names; only the module differs, and the names of ``RobotMode``'s values: pylibfranka
spells them ``Move``, ``Idle``, …, panda-python as libfranka's C++ does, ``kMove``,
``kIdle``, …. The end-effector pose comes from our model (its
end-effector frame is the peg tip on both arms, as in simulation), not from the robot's
``O_T_EE``, whose frame depends on what the robot was told in Desk.
"""

from __future__ import annotations

import numpy as np

from haptwin.control.arm.arm_state import ArmMode, ArmState
from haptwin.control.model import ArmModel

_BY_NAME = {
    "Move": ArmMode.MOVE,
    "Reflex": ArmMode.REFLEX,
    "Idle": ArmMode.IDLE,
    "Guiding": ArmMode.GUIDING,
    "UserStopped": ArmMode.USER_STOPPED,
    "AutomaticErrorRecovery": ArmMode.RECOVERY,
    "Other": ArmMode.OTHER,
}
#: libfranka ``RobotMode`` names → ``ArmMode``: pylibfranka's (``Move``) and
#: panda-python's (``kMove``).
MODES = {**_BY_NAME, **{"k" + name: mode for name, mode in _BY_NAME.items()}}


#: The error a state carries when the robot's clock did not advance since the last one
#: (a cached state, a silent robot): the arm's watch latches it.
CLOCK_STOPPED = "state_clock_stopped"


def mode_of(robot_mode: object) -> ArmMode:
    """``ArmMode`` of a libfranka ``RobotMode`` value (``OTHER`` when unknown)."""
    name = getattr(robot_mode, "name", str(robot_mode).rsplit(".", 1)[-1])
    return MODES.get(name, ArmMode.OTHER)


def error_names(errors: object) -> tuple[str, ...]:
    """Names of the errors set in a libfranka ``Errors`` (empty when none)."""
    if not errors:
        return ()
    names = tuple(
        n
        for n in dir(errors)
        if not n.startswith("_") and isinstance(getattr(errors, n), bool) and getattr(errors, n)
    )
    return names or ("other_error",)


def to_arm_state(
    robot_state: object, model: ArmModel, time_s: float, tau_offset: np.ndarray | None = None
) -> ArmState:
    """The ``ArmState`` of one libfranka ``RobotState``.

    Args:
        robot_state: pylibfranka's or panda-python's ``RobotState``.
        model: the arm's model (end-effector pose at the measured q).
        time_s: the state's time [s] on the clock both arm processes share.
        tau_offset: the torque sensor's offset at rest [N·m], (7,), removed from τ_J
            (``startup.measure_at_rest``); ``None``: none.
    """
    rs = robot_state
    q = np.array(rs.q, dtype=float)
    tau_J = np.array(rs.tau_J, dtype=float)
    if tau_offset is not None:
        tau_J -= tau_offset
    position, rotation = model.ee_pose(q)
    return ArmState(
        time=time_s,
        q=q,
        dq=np.array(rs.dq, dtype=float),
        tau_J=tau_J,
        tau_J_d=np.array(rs.tau_J_d, dtype=float),
        ee_position=position,
        ee_rotation=rotation,
        mode=mode_of(rs.robot_mode),
        errors=error_names(rs.current_errors),
        command_success_rate=float(rs.control_command_success_rate),
    )
