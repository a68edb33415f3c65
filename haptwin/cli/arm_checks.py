"""``haptwin doctor --config lab.toml --arms``: each real arm connected and measured at rest.

Nothing moves: each arm is read outside torque control, as the arm process reads it
before control starts (``runtime.arm_process``): its mode and errors, the collision
thresholds and payload set, the robot's gravity against haptwin's (refused beyond
0.5 N·m unless the lab file names the model, ``drivers.robot_gravity``), and half a
second of the torque sensor at rest: its noise and its offset, which the arm process
removes from every later τ_J (``startup.measure_at_rest``).
"""

from __future__ import annotations

from typing import Any

from haptwin.control.arm.startup import measure_at_rest
from haptwin.control.lab_config import LabConfig
from haptwin.control.limits import JointLimits
from haptwin.runtime.arm_process import ArmProcessConfig, check_ready, lab_driver, lab_models
from haptwin.runtime.process import ProcessConfig


def check_arm(role: str, lab: LabConfig, process: ProcessConfig) -> dict[str, Any]:
    """One arm's start-up checks and its sensor at rest: ``ok``, ``error`` (the refusal,
    named), ``gravity``, ``gravity_diff_nm``, ``tau_offset_nm`` (7) and
    ``noise_std_nm`` (7)."""
    out: dict[str, Any] = {"ok": False, "error": ""}
    try:
        models = lab_models(ArmProcessConfig(role, lab, process))
        JointLimits.of(lab.arm(role).robot).apply_to(models[role])
        driver = lab_driver(role, lab, models[role], process.sim)
        check_ready(role, driver.first_state())
        payload = models["slave"].payload if role == "slave" else None
        diff = driver.configure(lab.collision, payload, lab.arm(role).gravity)
        noise, offset = measure_at_rest(driver)
    except Exception as exc:  # haptwin's refusals and the robot library's own errors
        out["error"] = str(exc) or type(exc).__name__
        return out
    out.update(
        ok=True,
        gravity=driver.info()["gravity"],
        gravity_diff_nm=round(diff, 3),
        tau_offset_nm=[round(float(v), 3) for v in offset],
        noise_std_nm=[round(float(v) ** 0.5, 4) for v in noise.measurement],
    )
    return out


def check_arms(lab: LabConfig, process: ProcessConfig) -> dict[str, dict[str, Any]]:
    """``check_arm`` of both arms."""
    return {role: check_arm(role, lab, process) for role in ("master", "slave")}


def format_arms(arms: dict[str, dict[str, Any]]) -> list[str]:
    """Report lines for a person."""
    lines = []
    for role, arm in arms.items():
        if not arm["ok"]:
            lines.append(f"  arm {role}: FAIL: {arm['error']}")
            continue
        lines.append(
            f"  arm {role}: gravity {arm['gravity']} (robot vs haptwin, max "
            f"{arm['gravity_diff_nm']} N·m); torque offset at rest, removed [N·m]: "
            f"{arm['tau_offset_nm']}; noise std [N·m]: {arm['noise_std_nm']}"
        )
    return lines
