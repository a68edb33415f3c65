"""Per-tick trial data in memory: named columns, appended a row per tick, no disk I/O.

The layout is one table of float64 columns; vector quantities are spread over columns
``name_0 … name_{n-1}`` (``q_m_0`` … ``q_m_6``), so any columnar reader gets plain
numbers. The console side writes it to Parquet (``server.trial_log``).
"""

from __future__ import annotations

import numpy as np

#: (name, width) of every logged quantity, in row order. _m = master, _s = slave.
FIELDS: tuple[tuple[str, int], ...] = (
    ("t", 1),  # simulated time [s]
    ("segment", 1),  # task_plan.Segment value
    ("fine", 1),  # 1 in a fine-manipulation region, 0 in the gross one
    ("q_m", 7),
    ("dq_m", 7),
    ("tau_J_m", 7),
    ("tau_ext_m", 7),
    ("x_m", 3),
    ("q_s", 7),
    ("dq_s", 7),
    ("tau_J_s", 7),
    ("tau_ext_s", 7),
    ("x_s", 3),
    ("tau_cmd_m", 7),  # command sent to the master, after safety [N·m]
    ("tau_cmd_s", 7),  # command sent to the slave, after safety [N·m]
    ("tau_real", 7),  # master real channel [N·m]
    ("tau_virtual", 7),  # master virtual channel [N·m]
    ("tau_mixed", 7),  # weighted sum before safety [N·m]
    ("tau_h", 7),  # operator's joint torque on the master, J_mᵀ f_h [N·m]
    ("f_h", 3),  # operator's hand force at the master's end effector [N]
    ("x_ref", 3),  # operator's hand reference [m]
    ("f_fixture", 3),  # virtual force of eq. 1 at the slave's end effector [N]
    ("w_real", 1),
    ("w_virtual", 1),
    ("puck", 3),  # puck base centre [m]
    ("contact_force", 1),  # largest normal force on the slave or peg [N]
)


def column_names() -> list[str]:
    """Flat column names in row order."""
    names = []
    for name, width in FIELDS:
        names += [name] if width == 1 else [f"{name}_{i}" for i in range(width)]
    return names


WIDTH = sum(width for _, width in FIELDS)
_SLICES = [
    (stop - width, stop)
    for (_, width), stop in zip(FIELDS, np.cumsum([w for _, w in FIELDS]).tolist(), strict=True)
]


class TrialRecord:
    """Rows of ``FIELDS`` grown in blocks; ``append`` takes the parts in ``FIELDS`` order."""

    def __init__(self, block_rows: int = 10_000) -> None:
        self._block_rows = block_rows
        self._blocks: list[np.ndarray] = [np.empty((block_rows, WIDTH))]
        self._row = 0
        self.rows = 0

    def append(self, parts: list) -> None:
        """Add one tick: scalars and arrays in ``FIELDS`` order."""
        if self._row == self._block_rows:
            self._blocks.append(np.empty((self._block_rows, WIDTH)))
            self._row = 0
        row = self._blocks[-1][self._row]
        for (start, stop), value in zip(_SLICES, parts, strict=True):
            row[start:stop] = value
        self._row += 1
        self.rows += 1

    def table(self) -> np.ndarray:
        """All rows as one (rows, WIDTH) array."""
        full = self._blocks[:-1] + [self._blocks[-1][: self._row]]
        return np.concatenate(full, axis=0)

    def columns(self) -> dict[str, np.ndarray]:
        """Every column by name."""
        table = self.table()
        return {name: table[:, i] for i, name in enumerate(column_names())}
