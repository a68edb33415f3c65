"""The one row layout of per-tick state: telemetry, trial records and Parquet logs.

A row is flat float64; a vector quantity of width n spreads over columns
``name_0 … name_{n-1}`` (``q_m_0`` … ``q_m_6``). Integers (codes, counters, bit masks)
are stored exactly as float64 (below 2^53). ``_m`` is the master, ``_s`` the slave.
"""

from __future__ import annotations

import numpy as np

from haptwin.control.arm.safety import Fault
from haptwin.control.ipc.lab_link import RECORD_FIELDS, ROW_FIELDS
from haptwin.task.trial_state import TrialState as TrialState

_RECORD_WIDTHS = dict(RECORD_FIELDS)


def _arm(name: str, suffix: str) -> tuple[str, int]:
    """The row field ``<name>_<suffix>`` of a lab-link record field (``lab_link.ROW_FIELDS``),
    of the record's width: the field is declared once, in ``lab_link.RECORD_FIELDS``."""
    assert suffix in ROW_FIELDS[name], (name, suffix)
    return f"{name}_{suffix}", _RECORD_WIDTHS[name]


#: (name, width) of every quantity, in row order.
FIELDS: tuple[tuple[str, int], ...] = (
    ("t", 1),  # simulated (or robot) time [s]
    ("segment", 1),  # task_plan.Segment of the simulated operator, -1 when none
    ("fine", 1),  # 1 in a fine-manipulation region, 0 in the gross one
    _arm("q", "m"),
    _arm("dq", "m"),
    _arm("tau_J", "m"),
    _arm("tau_ext", "m"),
    _arm("x", "m"),
    ("R_m", 9),  # master end-effector orientation, rotation matrix row by row
    _arm("q", "s"),
    _arm("dq", "s"),
    _arm("tau_J", "s"),
    _arm("tau_ext", "s"),
    _arm("x", "s"),
    ("R_s", 9),  # slave end-effector orientation, rotation matrix row by row
    _arm("tau_cmd", "m"),  # command sent to the master, after safety [N·m]
    _arm("tau_cmd", "s"),  # command sent to the slave, after safety [N·m]
    ("tau_real", 7),  # master real channel [N·m]
    ("tau_virtual", 7),  # master virtual channel [N·m]
    ("tau_mixed", 7),  # weighted sum before safety [N·m]
    ("tau_h", 7),  # operator's joint torque on the master, J_mᵀ f_h [N·m]
    ("f_h", 3),  # operator's hand force at the master's end effector [N]
    ("x_ref", 3),  # operator's hand reference [m]
    ("f_fixture", 3),  # virtual force of eq. 1 at the slave's end effector [N]
    # What the simulation knows and a lab does not (zeros from real arms) [N·m]:
    _arm("tau_ext_true", "m"),  # −Jᵀ f of the hands and contacts on the master (τ_J − g's sign)
    _arm("tau_ext_true", "s"),  # the same on the slave
    _arm("tau_ext_ideal", "m"),  # τ_J − g of a noiseless sensor on a perfectly modelled master
    _arm("tau_ext_ideal", "s"),  # the same on the slave
    ("w_real", 1),
    ("w_virtual", 1),  # live channel weights
    ("puck", 3),  # puck base centre [m]
    ("contact_force", 1),  # net contact force of the world on the slave and its peg [N]
    # -- loop and console state ------------------------------------------------------
    ("tick", 1),  # tick counter since the process started
    ("condition", 1),  # 0 none, 1 position, 2 torque (CONDITION_CODES)
    ("trial_state", 1),  # TrialState code
    ("trial_id", 1),  # id of the current (or last) trial, 0 before the first
    ("autopilot", 1),  # 1 when the simulated operator drives the master
    _arm("faults", "m"),
    _arm("faults", "s"),  # bit masks of latched safety faults (FAULT_BITS)
    _arm("errors", "m"),
    _arm("errors", "s"),  # bit masks of arm errors (ERROR_BITS)
    ("fixture_gain", 1),
    ("fixture_distance", 1),  # [N], [m]
    ("layout_version", 1),  # bumped at each obstacle change
    ("compute_us", 1),  # this tick's compute time [µs]
    ("lateness_us", 1),  # how late this tick started against its deadline [µs]
    ("late_ticks", 1),  # ticks more than 500 µs late, since start
    ("missed_ticks", 1),  # deadlines skipped entirely, since start
    ("master_cap", 1),  # factor the master cap scaled its rendered torque by, 1 when not biting
    # -- the link as each receiver measured it (control.link.delay.LinkStats) -----------------
    _arm("link_delay", "m"),  # one-way delay of the latest slave → master arrival [s]
    _arm("link_jitter", "m"),  # its interarrival jitter [s]
    _arm("link_loss", "m"),  # fraction of slave → master packets lost
    _arm("link_delay", "s"),  # the same for master → slave, measured at the slave
    _arm("link_jitter", "s"),
    _arm("link_loss", "s"),
    _arm("link_refused", "m"),  # network link messages the master's end refused, by LINK_REFUSALS
    _arm("link_refused", "s"),  # the same at the slave's end (counts since its process started)
    # -- passivity per joint (control.link.passivity): zeros when off ------------------------
    _arm("energy_obs", "m"),  # master port's observed energy [J] (TDPA: W; two-layer: tank level)
    _arm("energy_obs", "s"),  # slave port's observed energy [J]
    _arm("energy_diss", "m"),  # energy the master's passivity controller dissipated so far [J]
    _arm("energy_diss", "s"),  # the same on the slave [J]
    # -- the robot's echo (ArmState.tau_J_d): the last command it received -------------
    _arm("tau_J_d", "m"),  # [N·m]; its rate limit's reference (tau_cmd_m is what we sent)
    _arm("tau_J_d", "s"),  # the same for the slave
    ("trial_clock", 1),  # time on the trial's clock [s] (Trial.clock), 0 before it runs
    # -- the arm lifecycle (lab_link.Phase codes): connecting … align, coupled ----------
    _arm("phase", "m"),
    _arm("phase", "s"),
    _arm("awaiting", "m"),  # lab_link.Motion code of the start-up motion waiting for the word
    _arm("awaiting", "s"),
    # -- the slave's saturation (control.laws.slave_saturation) ----------------------------
    _arm("saturation", "s"),  # what bounded its reference: 1 velocity, 2 accel., 4 contact
    _arm("saturation_count", "s"),  # ticks with any of them since the process started
)

CONDITION_CODES = ("none", "position", "torque")
#: Latched faults by bit, in ``Fault``'s order (a mask's bit i is ``FAULT_BITS[i]``).
FAULT_BITS: tuple[str, ...] = tuple(fault.value for fault in Fault)
#: Why a network link end refused a message (``control.ipc.link_session``), in the order
#: of the ``link_refused_*`` columns.
LINK_REFUSALS = (
    "malformed",  # wrong size, magic, version or sender role
    "bad_signature",  # its signature does not verify: not made with the lab's key
    "other_session",  # of no session this end has open: a recorded earlier session
    "replayed",  # a sequence number not above the newest taken: this session's own, again
)
ERROR_BITS = (
    "joint_position_limits_violation",
    "joint_velocity_violation",
    "command_not_finite",
    # real arms (libfranka ``Errors`` names); any other libfranka error is "other_error"
    "communication_constraints_violation",
    "joint_reflex",
    "cartesian_reflex",
    "tau_j_range_violation",
    "power_limit_violation",
    "controller_torque_discontinuity",
    "instability_detected",
    "self_collision_avoidance_violation",
    "other_error",
)


def column_names() -> list[str]:
    """Flat column names in row order."""
    names: list[str] = []
    for name, width in FIELDS:
        names += [name] if width == 1 else [f"{name}_{i}" for i in range(width)]
    return names


WIDTH = sum(width for _, width in FIELDS)
#: (start, stop) of each field in a row, in ``FIELDS`` order.
SLICES: tuple[tuple[int, int], ...] = tuple(
    (stop - width, stop)
    for (_, width), stop in zip(FIELDS, np.cumsum([w for _, w in FIELDS]).tolist(), strict=True)
)
#: Column index of each field's first column.
INDEX: dict[str, int] = {name: start for (name, _), (start, _) in zip(FIELDS, SLICES, strict=True)}


def bits(names: tuple[str, ...] | list[str], table: tuple[str, ...]) -> int:
    """Bit mask of ``names`` in ``table`` (unknown names ignored)."""
    return sum(1 << table.index(n) for n in names if n in table)


def unbits(mask: float, table: tuple[str, ...]) -> list[str]:
    """Names whose bits are set in ``mask``."""
    m = int(mask)
    return [name for i, name in enumerate(table) if m >> i & 1]


def field(rows: np.ndarray, name: str) -> np.ndarray:
    """One field of one row (width,) or of many rows (n, width); scalars squeezed."""
    start, stop = SLICES[[f for f, _ in FIELDS].index(name)]
    out = rows[..., start:stop]
    return out[..., 0] if stop - start == 1 else out
