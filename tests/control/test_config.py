import pytest

from haptwin.control.config import (
    ChannelWeights,
    Condition,
    CouplingConfig,
    FixtureConfig,
    JointGains,
    SafetyConfig,
    TorqueCouplingConfig,
)
from haptwin.errors import ConfigError


def test_defaults_are_the_papers_values():
    cfg = CouplingConfig()
    assert cfg.slave.kp == (240, 240, 240, 240, 100, 60, 20)
    assert cfg.slave.kd == (20, 20, 20, 20, 12, 10, 6)
    assert cfg.position.kp == (120, 120, 120, 120, 20, 20, 4)
    assert cfg.position.kd == (7.5, 7.5, 7.5, 7.5, 2.25, 2.25, 0.75)
    assert cfg.torque.k_tau == (0.9, 0.9, 0.45, 0.9, 0.45, 0.9, 0.9)
    assert cfg.torque.squash_threshold == 1.0
    assert cfg.weights == ChannelWeights(1.0, 1.0)
    assert cfg.safety.watchdog_s == 0.020


def test_condition_is_parsed_from_its_name():
    assert CouplingConfig(condition="position").condition is Condition.POSITION
    with pytest.raises(ConfigError, match="valid: none, position, torque"):
        CouplingConfig(condition="force")


@pytest.mark.parametrize(
    "factory, name",
    [
        (lambda: JointGains(kp=(1,) * 6, kd=(1,) * 7), "kp"),
        (lambda: JointGains(kp=(1,) * 7, kd=(-1,) * 7), "kd"),
        (lambda: TorqueCouplingConfig(k_tau=(1.5,) * 7), "k_tau"),
        (lambda: TorqueCouplingConfig(squash_threshold=float("nan")), "squash_threshold"),
        (lambda: FixtureConfig(gain=-1.0), "fixture.gain"),
        (lambda: FixtureConfig(distance=0.0), "fixture.distance"),
        (lambda: SafetyConfig(watchdog_s=0.0), "watchdog_s"),
        (lambda: CouplingConfig(switch_time=-1.0), "switch_time"),
    ],
)
def test_bad_values_name_the_parameter(factory, name):
    with pytest.raises(ConfigError, match=name):
        factory()
