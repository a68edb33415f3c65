"""One arm process's record for the lab link and row for its telemetry ring.

Each arm process writes its own side's columns from its state and output, and the other
side's from that side's latest record, so that either ring shows both arms. The master's
row also carries its trial (state, id, the fine/gross flag of the slave's peg tip), as
the simulation's does. Columns that only the simulation has (hand, puck, contact force)
stay zero.
"""

from __future__ import annotations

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


def fill_row(
    row: np.ndarray,
    loop: ArmLoop,
    own: np.ndarray,
    peer: np.ndarray | None,
    layout_version: int,
    trial: Trial | None = None,
) -> np.ndarray:
    """The telemetry row (WIDTH,) of this tick from both records, the master's output and
    the trial (the master's process runs it; its columns stay zero without one)."""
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
    row[INDEX["tick"]] = own[RECORD["tick"]]
    row[INDEX["layout_version"]] = layout_version
    return row
