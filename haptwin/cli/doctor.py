"""``haptwin doctor``: build both models and the scene and say whether they agree."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import shutil
from typing import Any

import mujoco
import numpy as np
import pinocchio

from haptwin import __version__
from haptwin.cli.realtime_checks import format_checks, realtime_checks, realtime_ok, refusal
from haptwin.control.lab_config import EXTRAS, ROBOT_TYPES, LabConfig
from haptwin.runtime import dedicated_core
from haptwin.sim.consistency import gravity_disagreement, median_step_us
from haptwin.sim.world import SimConfig, TwinWorld

#: Tolerance on |g_pinocchio − g_mujoco| for the models to count as the same robot.
GRAVITY_TOLERANCE_NM = 1e-6

_OPTIONAL = {
    "pylibfranka": "real FR3 arms; install with pip install -e '.[fr3]'",
    "panda_py": "real Panda arms (system 4.x); install with pip install -e '.[panda]'",
    "playwright": "browser tests",
}


def _optional_packages() -> dict[str, dict[str, Any]]:
    found = {}
    for module, purpose in _OPTIONAL.items():
        present = importlib.util.find_spec(module) is not None
        found[module] = {"found": present, "for": purpose}
    return found


def _task_objects(world: TwinWorld) -> list[str]:
    """Names of the task's bodies that the compiled world really contains."""
    layout = world.config.scene.layout
    bodies = {
        "table": "table",
        "start_hole": "start_hole",
        "puck": "puck",
        "finish_hole": "finish_hole",
        "peg": "slave_peg",
    }
    found = [
        name
        for name, body in bodies.items()
        if mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, body) >= 0
    ]
    placed = {name for name, _ in world.obstacle_slots()}
    return found + [o.name for o in layout.obstacles if o.name in placed]


def _lab_arms(lab: LabConfig) -> dict[str, dict[str, Any]]:
    """Per arm of ``lab``: its robot, address, driver package and whether it is installed."""
    out = {}
    for role in ("master", "slave"):
        arm = lab.arm(role)
        package = ROBOT_TYPES[arm.robot]
        out[role] = {
            "robot": arm.robot,
            "address": arm.address,
            "package": package,
            "found": importlib.util.find_spec(package) is not None,
            "install": f"pip install -e '{EXTRAS[arm.robot]}'",
        }
    return out


def run_doctor(
    config: SimConfig | None = None, lab: LabConfig | None = None, allow_no_rt: bool = False
) -> dict[str, Any]:
    """Everything ``haptwin doctor --json`` prints, as a dict; with ``lab``, also whether
    each arm's driver package is installed and the machine is set up for real-time
    control (``cli.realtime_checks``); a missing package or a failed required check
    fails the report (``realtime_refusal`` names each missing item), unless
    ``allow_no_rt`` (or the lab file's ``allow_no_rt``) allows running without."""
    world = TwinWorld(config)
    gravity = gravity_disagreement(world, samples=100)
    step_us = median_step_us(world)
    slave_payload = world.slave.model.payload
    arms = {
        "master": {
            "dof": world.master.model.dof,
            "moving_mass_kg": round(world.master.model.total_mass, 4),
        },
        "slave": {
            "dof": world.slave.model.dof,
            "moving_mass_kg": round(world.slave.model.total_mass, 4),
            "payload_kg": round(slave_payload.mass, 4) if slave_payload else 0.0,
        },
    }
    objects = _task_objects(world)
    ok = (
        all(a["dof"] == 7 for a in arms.values())
        and gravity < GRAVITY_TOLERANCE_NM
        and bool(np.all(np.isfinite(world.neutral_q)))
        and "puck" in objects
    )
    lab_arms = _lab_arms(lab) if lab is not None else None
    realtime = realtime_checks() if lab is not None else None
    # simulated arms need no real-time machine: nobody is at their master
    allowed = allow_no_rt or (lab is not None and (lab.allow_no_rt or lab.simulated))
    if lab_arms is not None:
        ok = ok and all(a["found"] for a in lab_arms.values())
    refused = ""
    if realtime is not None:
        ok = ok and realtime_ok(realtime, allowed)
        refused = "" if allowed else refusal(realtime)
    return {
        "ok": ok,
        "version": __version__,
        "lab": lab_arms,
        "realtime": realtime,
        "realtime_enforced": None if lab is None or lab.simulated else not allowed,
        "realtime_refusal": refused,
        # Advice only: the default shared pacing needs none of it.
        "dedicated_core": dedicated_core.options().as_dict(),
        "arms": arms,
        "gravity_max_abs_diff_nm": gravity,
        "gravity_tolerance_nm": GRAVITY_TOLERANCE_NM,
        "step_us": round(step_us, 2),
        "timestep_s": world.timestep,
        "task_objects": objects,
        "neutral_q_rad": [round(float(v), 6) for v in world.neutral_q],
        "libraries": {
            "mujoco": mujoco.__version__,
            "pinocchio": pinocchio.__version__,
            "numpy": np.__version__,
            "example-robot-data": importlib.metadata.version("example-robot-data"),
        },
        "optional_packages": _optional_packages(),
        "chromium": shutil.which("chromium") or shutil.which("chromium-browser"),
    }


def format_report(report: dict[str, Any]) -> str:
    """The doctor's findings for a person."""
    mark = "OK " if report["ok"] else "FAIL"
    lines = [f"[{mark}] haptwin {report['version']}"]
    for name, arm in report["arms"].items():
        extra = f", payload {arm['payload_kg']} kg" if "payload_kg" in arm else ""
        lines.append(f"  {name}: {arm['dof']} DoF, moving mass {arm['moving_mass_kg']} kg{extra}")
    lines.append(
        f"  gravity, pinocchio vs MuJoCo: max |diff| {report['gravity_max_abs_diff_nm']:.2e} N·m "
        f"(tolerance {report['gravity_tolerance_nm']:.0e})"
    )
    lines.append(f"  world step (both arms, 1 kHz): median {report['step_us']} µs")
    lines.append(f"  task objects: {', '.join(report['task_objects'])}")
    for module, info in report["optional_packages"].items():
        state = "found" if info["found"] else "not installed"
        lines.append(f"  {module}: {state} ({info['for']})")
    lines.append(f"  chromium: {report['chromium'] or 'not found (apt-get install -y chromium)'}")
    lines.append(format_dedicated_core(report["dedicated_core"]))
    for role, arm in (report.get("lab") or {}).items():
        state = "found" if arm["found"] else f"MISSING: {arm['install']}"
        lines.append(f"  lab {role}: {arm['robot']} at {arm['address']}, {arm['package']} {state}")
    if report.get("realtime") is not None:
        lines.append("  real-time set-up of this machine:")
        lines += format_checks(report["realtime"], report["realtime_enforced"] is False)
        if report["realtime_enforced"] is None:
            lines.append("  simulated arms: they need no real-time machine")
    if report.get("arm_checks"):
        from haptwin.cli.arm_checks import format_arms

        lines.append("  the arms, read at rest (nothing moved):")
        lines += format_arms(report["arm_checks"])
    if report.get("realtime_refusal"):
        lines.append(f"REFUSED: {report['realtime_refusal']}")
    return "\n".join(lines)


def format_dedicated_core(core: dict[str, Any]) -> str:
    """One line on what ``haptwin up --pacing dedicated`` would get on this machine."""
    runtime = core["sched_rt_runtime_us"]
    isolated = ",".join(map(str, core["isolated_cpus"])) or "none"
    if not core["usable"]:
        return f"  dedicated-core pacing: not available\n      fix: {core['refusal']}"
    ways = []
    if core["isolated_cpus"]:
        ways.append(f"isolated CPU {core['isolated_cpus'][0]}")
    if runtime == dedicated_core.UNTHROTTLED:
        ways.append("real-time throttle already off")
    elif core["can_lift_throttle"]:
        ways.append(f"real-time throttle lifted while it runs (now {runtime} µs)")
    return f"  dedicated-core pacing: available ({'; '.join(ways)}; isolated CPUs: {isolated})"
