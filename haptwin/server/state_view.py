"""Telemetry rows as the JSON the console and the API show."""

from __future__ import annotations

import numpy as np

from haptwin.control.ipc.lab_link import Phase
from haptwin.control.ipc.layout import (
    CONDITION_CODES,
    ERROR_BITS,
    FAULT_BITS,
    LINK_REFUSALS,
    TrialState,
    field,
    unbits,
)
from haptwin.task.plan import Segment


def _vec(row: np.ndarray, name: str) -> list[float]:
    return [round(float(v), 6) for v in field(row, name)]


def _segment(row: np.ndarray) -> str | None:
    """The simulated operator's task segment, e.g. ``"insert_puck"``; ``None`` when none."""
    code = int(field(row, "segment"))
    return Segment(code).label if code in Segment._value2member_map_ else None


def _phase(row: np.ndarray, name: str) -> str:
    code = int(field(row, name))
    return Phase(code).label if code in Phase._value2member_map_ else "unknown"


def _refused(row: np.ndarray, suffix: str) -> dict[str, int]:
    """The network link's refusals at one receiving end, by ``LINK_REFUSALS`` reason."""
    counts = field(row, f"link_refused_{suffix}")
    return {name: int(n) for name, n in zip(LINK_REFUSALS, counts, strict=True)}


def _per_side(row: np.ndarray, name: str, scale: float) -> dict:
    """``name``'s value for each receiving side (``<name>_m``, ``<name>_s``), scaled."""
    return {
        "master": round(float(field(row, f"{name}_m")) * scale, 4),
        "slave": round(float(field(row, f"{name}_s")) * scale, 4),
    }


def row_state(row: np.ndarray) -> dict:
    """The console's view of one telemetry row."""
    tau_err = np.abs(field(row, "tau_ext_m") + field(row, "tau_ext_s"))
    return {
        "t": float(field(row, "t")),
        "tick": int(field(row, "tick")),
        "condition": CONDITION_CODES[int(field(row, "condition"))],
        "weights": {"real": float(field(row, "w_real")), "virtual": float(field(row, "w_virtual"))},
        "fixture": {
            "gain": float(field(row, "fixture_gain")),
            "distance": float(field(row, "fixture_distance")),
        },
        "trial_state": TrialState(int(field(row, "trial_state"))).label,
        "trial_id": int(field(row, "trial_id")),
        "trial_clock_s": round(float(field(row, "trial_clock")), 3),
        "segment": _segment(row),
        # each arm's lifecycle phase: "align" after a reset, then "coupled"
        "phase": {"master": _phase(row, "phase_m"), "slave": _phase(row, "phase_s")},
        "autopilot": bool(field(row, "autopilot")),
        "faults": {
            "master": unbits(field(row, "faults_m"), FAULT_BITS),
            "slave": unbits(field(row, "faults_s"), FAULT_BITS),
        },
        "errors": {
            "master": unbits(field(row, "errors_m"), ERROR_BITS),
            "slave": unbits(field(row, "errors_s"), ERROR_BITS),
        },
        "layout_version": int(field(row, "layout_version")),
        # factor the master cap scaled the rendered torque by; below 1 while it bites
        "master_cap": round(float(field(row, "master_cap")), 4),
        # what bounded the slave's reference this tick (control.laws.slave_saturation), and
        # on how many ticks so far
        "saturation": {
            "flags": [
                name
                for bit, name in ((1, "velocity"), (2, "acceleration"), (4, "contact"))
                if int(field(row, "saturation_s")) & bit
            ],
            "count": int(field(row, "saturation_count_s")),
        },
        "torque_error_nm": round(float(tau_err.mean()), 4),
        "master": {
            "q": _vec(row, "q_m"),
            "x": _vec(row, "x_m"),
            "tau_ext": _vec(row, "tau_ext_m"),
            "tau_cmd": _vec(row, "tau_cmd_m"),
        },
        "slave": {
            "q": _vec(row, "q_s"),
            "x": _vec(row, "x_s"),
            "tau_ext": _vec(row, "tau_ext_s"),
            "tau_cmd": _vec(row, "tau_cmd_s"),
        },
        "channels": {
            "real": _vec(row, "tau_real"),
            "virtual": _vec(row, "tau_virtual"),
            "mixed": _vec(row, "tau_mixed"),
        },
        "puck": _vec(row, "puck"),
        "hand_reference": _vec(row, "x_ref"),
        # the link between the sides as each receiving side measured it (control.link.delay),
        # and each port's passivity energies (zeros with passivity off)
        "link": {
            "delay_ms": _per_side(row, "link_delay", 1000.0),
            "jitter_ms": _per_side(row, "link_jitter", 1000.0),
            "loss": _per_side(row, "link_loss", 1.0),
            # network link messages each receiving end refused, by reason (link_session)
            "refused": {"master": _refused(row, "m"), "slave": _refused(row, "s")},
            "energy_observed_min_j": {
                "master": round(float(field(row, "energy_obs_m").min()), 6),
                "slave": round(float(field(row, "energy_obs_s").min()), 6),
            },
            "energy_dissipated_j": {
                "master": round(float(field(row, "energy_diss_m").sum()), 6),
                "slave": round(float(field(row, "energy_diss_s").sum()), 6),
            },
        },
        "loop": {
            "lateness_us": float(field(row, "lateness_us")),
            "compute_us": float(field(row, "compute_us")),
            "late_ticks": int(field(row, "late_ticks")),
            "missed_ticks": int(field(row, "missed_ticks")),
        },
    }
