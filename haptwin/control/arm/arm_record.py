"""One arm loop's record: what each tick tells the other arm (``ipc.lab_link.RECORD``).

Every carrier moves this record (the in-process lockstep pair, the shared-memory lab
link, the network peer); ``fill_record`` writes it from the loop and its arm's state,
and it is the one place τ_ext = τ_J − g(q) is computed for an arm under an ``ArmLoop``.
"""

from __future__ import annotations

import math

import numpy as np

from haptwin.control.arm.arm_state import ArmMode, ArmState
from haptwin.control.ipc.lab_link import RECORD
from haptwin.control.ipc.layout import ERROR_BITS, bits
from haptwin.control.ipc.obstacle_record import write_obstacles
from haptwin.task.layout import TaskLayout
from haptwin.task.plan import TaskView

TYPE_CHECKING = False
if TYPE_CHECKING:
    from haptwin.control.arm.arm_loop import ArmLoop

ARM_MODES = tuple(ArmMode)


def error_bits(errors: tuple[str, ...]) -> int:
    """``ERROR_BITS`` mask of robot errors; names outside the table count as other_error."""
    mask = _ERROR_MASKS.get(errors)
    if mask is None:
        known = [e if e in ERROR_BITS else "other_error" for e in errors]
        mask = bits(known, ERROR_BITS)
        if len(_ERROR_MASKS) < 256:  # the few error sets an arm reports, remembered
            _ERROR_MASKS[errors] = mask
    return mask


_ERROR_MASKS: dict[tuple[str, ...], int] = {}
_MODE_INDEX = {mode: i for i, mode in enumerate(ARM_MODES)}
#: The record's fields from ``time`` to ``tau_cmd``, adjacent, written by one concatenate.
_HEAD = slice(RECORD["time"], RECORD["tau_cmd"].stop)
_STATUS = slice(RECORD["faults"], RECORD["awaiting"] + 1)
assert RECORD["awaiting"] - RECORD["faults"] == 8


def fill_record(
    record: np.ndarray, loop: ArmLoop, state: ArmState, tau: np.ndarray, tick: int, rate: float
) -> np.ndarray:
    """This arm's record (RECORD_WIDTH,) for the lab link."""
    r = RECORD
    q = state.q
    np.concatenate(
        (
            (state.time, tick, int(loop.phase)),
            q,
            state.dq,
            state.tau_J,
            loop.side.model.external_torque(q, state.tau_J),
            state.ee_position,
            tau,
        ),
        out=record[_HEAD],
    )
    record[r["tau_J_d"]] = state.tau_J_d
    record[_STATUS] = (
        loop.fault_bits,
        error_bits(state.errors),
        _MODE_INDEX[state.mode],
        state.command_success_rate,
        loop.resets_seen,
        rate,
        getattr(loop.driver, "robot_time", 0.0),
        1.0 if loop.recovering else 0.0,
        int(loop.awaiting),
    )
    if loop.noise is not None:
        record[r["noise_r"]], record[r["noise_q"]] = loop.noise.measurement, loop.noise.process
    port = loop.side.port
    if port is not None:
        record[r["energy_out"]] = port.outgoing
        record[r["energy_obs"]] = port.observed
        record[r["energy_diss"]] = port.dissipated
    reference = getattr(loop.side, "reference", None)  # the slave's (slave_saturation)
    if reference is not None:
        coupled = loop.output is not None
        record[r["saturation"]] = int(reference.flags) if coupled else 0
        record[r["saturation_count"]] = reference.count
    return record


_TASK, _CONTACT = RECORD["task"], RECORD["contact"]


def write_task(record: np.ndarray, view: TaskView | None, contact: float = math.nan) -> None:
    """The slave's record carries its task as its world shows it (``view``; NaN without
    one: a real slave's) and the contact force on it [N]."""
    task = record[_TASK]
    if view is None:
        task[:] = math.nan
    else:
        task[0:3], task[3:6], task[6:9] = view.peg_tip, view.puck, view.puck_bottom
    record[_CONTACT] = contact


def read_task(record: np.ndarray) -> TaskView | None:
    """The task view a slave's record carries (``write_task``); ``None`` when it carries
    none (a real slave's, or no record yet)."""
    task = record[_TASK]
    if not np.all(np.isfinite(task)) or not task.any():
        return None
    return TaskView(peg_tip=task[0:3].copy(), puck=task[3:6].copy(), puck_bottom=task[6:9].copy())


def write_layout(record: np.ndarray, layout: TaskLayout, version: int) -> None:
    """The master's record carries the task's obstacles as its console last edited them,
    for the slave's keep-out (``ipc.obstacle_record``); rewritten only when ``version``
    (the layout's edit count) changes."""
    if record[RECORD["layout_version"]] != version + 1:
        write_obstacles(record[RECORD["obstacles"]], layout.obstacles)
        record[RECORD["layout_version"]] = version + 1
