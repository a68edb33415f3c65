"""``haptwin doctor --arms``: each arm read at rest against the fake pylibfranka."""

import numpy as np

from haptwin.cli.arm_checks import check_arms, format_arms
from haptwin.control.lab_config import ArmSpec, LabConfig
from haptwin.runtime.process import ProcessConfig
from tests.control import fake_pylibfranka as fake

NEUTRAL_Q = [-0.3, 0.0, 0.0, -2.2, 0.0, 2.2, 0.5]


def lab(**slave) -> LabConfig:
    return LabConfig(
        ArmSpec("fr3", "10.0.0.2", gravity="robot"),
        ArmSpec("fr3", "10.0.0.3", **{"gravity": "robot", **slave}),
        allow_no_rt=True,
    )


def test_the_torque_offset_at_rest_is_measured_and_shown(monkeypatch):
    fake.install(monkeypatch)
    fake.Scripted.q = NEUTRAL_Q
    fake.Scripted.tau_bias = [0.3, -0.2, 0.0, 0.1, 0.0, 0.05, -0.04]
    fake.Scripted.noise_std = 0.01
    arms = check_arms(lab(), ProcessConfig())
    for arm in arms.values():  # the robot's gravity (zero here) named in the file: τ_J − 0
        assert arm["ok"], arm
        # the mean of 500 samples: within 4 standard errors of the bias
        np.testing.assert_allclose(arm["tau_offset_nm"], fake.Scripted.tau_bias, atol=0.002)
    text = "\n".join(format_arms(arms))
    assert "arm slave: gravity robot" in text and "torque offset at rest, removed" in text
    assert fake.Scripted.controls_started == 0  # nothing moved


def test_a_gravity_disagreement_fails_the_arm_naming_the_joint(monkeypatch):
    fake.install(monkeypatch)
    fake.Scripted.q = NEUTRAL_Q
    arms = check_arms(lab(gravity="check"), ProcessConfig())  # franky-like zeros: refused
    assert arms["master"]["ok"] and not arms["slave"]["ok"]
    assert "slave: the robot's gravity and haptwin's disagree on joint" in arms["slave"]["error"]
    assert "arm slave: FAIL" in "\n".join(format_arms(arms))
