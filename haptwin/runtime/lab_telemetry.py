"""One arm process's record for the lab link and row for its telemetry ring.

Each arm process writes its own side's columns from its state and output, and the other
side's from that side's latest record, so that either ring shows both arms. The master's
row also carries its trial (state, id, the fine/gross flag of the slave's peg tip), as
the simulation's does. Columns that only a simulation has (the hands, the puck, the
contact force) come from a lab of simulated arms (the slave's record, the master's
simulated person) and stay zero with real arms.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.master_side import MasterOutput, MasterSide
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, ROW_FIELDS
from haptwin.control.ipc.layout import (
    CONDITION_CODES,
    FIELDS,
    INDEX,
    SLICES,
    WIDTH,
)
from haptwin.task.trial import Trial

_SL = {name: slice(a, b) for (name, _), (a, b) in zip(FIELDS, SLICES, strict=True)}
_TASK_PUCK = slice(RECORD["task"].start + 3, RECORD["task"].start + 6)
_TASK_CONTACT = RECORD["contact"]


def fill_row(
    row: np.ndarray,
    loop: ArmLoop,
    own: np.ndarray,
    peer: np.ndarray | None,
    layout_version: int,
    trial: Trial | None = None,
    person: Any = None,
) -> np.ndarray:
    """The telemetry row (WIDTH,) of this tick from both records, the master's output,
    the trial (the master's process runs it; its columns stay zero without one) and the
    simulated person on a simulated master (``sim.lab_arm.SimulatedLabArm``), if any."""
    assert row.shape == (WIDTH,) and own.shape == (RECORD_WIDTH,)
    mine, theirs = ("m", "s") if loop.role == "master" else ("s", "m")
    row[_SL["t"]] = own[RECORD["time"]]
    row[_SL["segment"]] = -1.0
    for rec, suffix in ((own, mine), (peer, theirs)):
        if rec is None:
            continue
        for name, arms in ROW_FIELDS.items():
            if suffix in arms:
                row[_SL[f"{name}_{suffix}"]] = rec[RECORD[name]]
    master = loop.side if isinstance(loop.side, MasterSide) else None
    out = loop.output if isinstance(loop.output, MasterOutput) else None
    if master is not None:
        row[_SL["condition"]] = CONDITION_CODES.index(master.condition.value)
        row[_SL["fixture_gain"]] = master.fixture.gain
        row[_SL["fixture_distance"]] = master.fixture.distance
        row[_SL["w_real"]], row[_SL["w_virtual"]] = master.weights.real, master.weights.virtual
    if out is not None:
        row[_SL["tau_real"]] = out.real
        row[_SL["tau_virtual"]] = out.virtual
        row[_SL["tau_mixed"]] = out.mixed
        row[_SL["f_fixture"]] = out.fixture_force
        row[INDEX["master_cap"]] = out.cap_scale
    else:
        for name in ("tau_real", "tau_virtual", "tau_mixed", "f_fixture"):
            row[_SL[name]] = 0.0
        row[INDEX["master_cap"]] = loop.cap_scale if master is not None else 1.0
    if trial is not None:
        row[INDEX["trial_state"]] = int(trial.state)
        row[INDEX["trial_id"]] = trial.id
        row[INDEX["fine"]] = 1.0 if trial.fine else 0.0
        row[INDEX["trial_clock"]] = trial.clock(float(own[RECORD["time"]]))
    slave = own if loop.role == "slave" else peer
    if slave is not None and np.isfinite(slave[_TASK_CONTACT]):  # a simulated slave's
        row[_SL["puck"]] = slave[_TASK_PUCK]
        row[INDEX["contact_force"]] = slave[_TASK_CONTACT]
    hands = None if person is None else person.hands
    if hands is not None:
        row[_SL["tau_h"]], row[_SL["f_h"]], row[_SL["x_ref"]] = person.hand_out
        row[INDEX["autopilot"]] = 1.0 if hands.autopilot else 0.0
        row[_SL["segment"]] = hands.segment
    row[INDEX["tick"]] = own[RECORD["tick"]]
    row[INDEX["layout_version"]] = layout_version
    return row
