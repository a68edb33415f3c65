"""One arm loop's record: what each tick tells the other arm (``ipc.lab_link.RECORD``).

Every carrier moves this record (the in-process lockstep pair, the shared-memory lab
link, the network peer); ``fill_record`` writes it from the loop and its arm's state,
and it is the one place τ_ext = τ_J − g(q) is computed for an arm under an ``ArmLoop``.
"""

from __future__ import annotations

import numpy as np

from haptwin.control.arm_state import ArmMode, ArmState
from haptwin.control.ipc.lab_link import RECORD
from haptwin.control.ipc.layout import ERROR_BITS, bits
from haptwin.control.ipc.obstacle_record import write_obstacles
from haptwin.task.layout import TaskLayout

TYPE_CHECKING = False
if TYPE_CHECKING:
    from haptwin.control.arm_loop import ArmLoop

ARM_MODES = tuple(ArmMode)


def error_bits(errors: tuple[str, ...]) -> int:
    """``ERROR_BITS`` mask of robot errors; names outside the table count as other_error."""
    known = [e if e in ERROR_BITS else "other_error" for e in errors]
    return bits(known, ERROR_BITS)


def fill_record(
    record: np.ndarray, loop: ArmLoop, state: ArmState, tau: np.ndarray, tick: int, rate: float
) -> np.ndarray:
    """This arm's record (RECORD_WIDTH,) for the lab link."""
    r = RECORD
    record[r["time"]] = state.time
    record[r["tick"]] = tick
    record[r["phase"]] = int(loop.phase)
    record[r["q"]] = state.q
    record[r["dq"]] = state.dq
    record[r["tau_J"]] = state.tau_J
    record[r["tau_ext"]] = loop.side.model.external_torque(state.q, state.tau_J)
    record[r["x"]] = state.ee_position
    record[r["tau_cmd"]] = tau
    record[r["tau_J_d"]] = state.tau_J_d
    record[r["faults"]] = loop.fault_bits
    record[r["errors"]] = error_bits(state.errors)
    record[r["mode"]] = ARM_MODES.index(state.mode)
    record[r["success_rate"]] = state.command_success_rate
    record[r["resets_seen"]] = loop.resets_seen
    record[r["rate_hz"]] = rate
    record[r["robot_time"]] = getattr(loop.driver, "robot_time", 0.0)
    record[r["recovering"]] = 1.0 if loop.recovering else 0.0
    record[r["awaiting"]] = int(loop.awaiting)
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


def write_layout(record: np.ndarray, layout: TaskLayout, version: int) -> None:
    """The master's record carries the task's obstacles as its console last edited them,
    for the slave's keep-out (``ipc.obstacle_record``); rewritten only when ``version``
    (the layout's edit count) changes."""
    if record[RECORD["layout_version"]] != version + 1:
        write_obstacles(record[RECORD["obstacles"]], layout.obstacles)
        record[RECORD["layout_version"]] = version + 1
