"""One arm loop for every arm: the simulation's tick and the lab's tick both run
``ArmLoop.step``, and no second lifecycle exists beside it."""

from __future__ import annotations

import ast
import pathlib
import re

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.ipc.lab_link import Phase
from haptwin.sim.session import SimSession

ROOT = pathlib.Path(__file__).resolve().parents[1] / "haptwin"


def _calls_in(path: pathlib.Path, function: str) -> set[str]:
    """The attribute names called inside ``function`` of the module at ``path``."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == function:
            return {
                call.func.attr
                for call in ast.walk(node)
                if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
            }
    raise AssertionError(f"{function} not in {path}")


def test_the_simulation_s_tick_steps_each_arm_s_loop_once(monkeypatch):
    session = SimSession(calibrate=False)
    stepped: list[str] = []
    real_step = ArmLoop.step

    def step(self, state, peer, now):
        stepped.append(self.role)
        return real_step(self, state, peer, now)

    monkeypatch.setattr(ArmLoop, "step", step)
    for _ in range(20):
        session.tick()
    assert stepped == ["master", "slave"] * 20
    # the loop's phases, as the lab's arms run them, reach the session's telemetry
    assert session.pair.master_loop.phase is Phase.COUPLED
    assert session.pair.slave_loop.phase is Phase.COUPLED


def test_the_lab_s_arm_process_and_the_simulation_call_the_same_loop_step():
    # The lab's tick (runtime.arm_process.arm_main) builds an ArmLoop and calls its step;
    # the simulation's (sim.session.SimSession.tick) calls the lockstep pair's step,
    # which calls ArmLoop.step for each arm (the test above counts those calls).
    arm_process = (ROOT / "runtime" / "arm_process.py").read_text()
    assert re.search(r"loop = ArmLoop\(", arm_process)
    assert "step" in _calls_in(ROOT / "runtime" / "arm_process.py", "arm_main")
    assert "step" in _calls_in(ROOT / "sim" / "session.py", "tick")
    lockstep = _calls_in(ROOT / "control" / "link" / "lockstep.py", "step")
    assert "step" in lockstep and "fill_record" not in lockstep  # a function, not a method


def test_no_arm_lifecycle_beside_the_arm_loop():
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        text = path.read_text()
        for match in re.finditer(r"class \w*Lifecycle\b|def control_main\b|def arm_main\b", text):
            found.append((path.relative_to(ROOT).as_posix(), match.group()))
    lifecycles = [f for f in found if "Lifecycle" in f[1]]
    assert lifecycles == [], lifecycles
    assert ("runtime/arm_process.py", "def arm_main") in found
