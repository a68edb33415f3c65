import subprocess
import sys

import pytest

from haptwin.errors import ConfigError
from haptwin.runtime.config_file import load_process_config


def test_a_lab_file_sets_condition_weights_fixture_obstacles_and_seed(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(
        'seed = 3\nautopilot = true\n[coupling]\ncondition = "position"\n'
        "weights = { real = 1.0, virtual = 0.5 }\nfixture = { gain = 3.0, distance = 0.05 }\n"
        '[[obstacles]]\nname = "post_a"\nx = 0.62\ny = -0.06\n'
    )
    config = load_process_config(path)
    assert config.sim.seed == 3 and config.autopilot is True
    assert config.coupling.condition.value == "position"
    assert config.coupling.weights.virtual == 0.5 and config.coupling.fixture.gain == 3.0
    assert [o.name for o in config.sim.scene.layout.obstacles] == ["post_a"]


@pytest.mark.parametrize(
    "text, match",
    [
        ('[coupling]\ncondition = "force"\n', "unknown condition"),
        ("[coupling]\nweights = { real = 7.0, virtual = 1.0 }\n", "weights.real"),
        ('[[obstacles]]\nname = "on_hole"\nx = 0.50\ny = -0.30\n', "overlaps the start_hole"),
        ("speed = 3\n", "unknown keys"),
        ("this is not toml", "not a readable TOML"),
    ],
)
def test_bad_files_are_refused_with_the_reason(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_process_config(path)


def test_haptwin_up_refuses_a_bad_or_missing_file_before_starting_anything(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "haptwin.cli.main", "up", "--config", str(tmp_path / "none.toml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "no such file" in proc.stderr


def test_overlapping_obstacles_in_the_file_are_refused_through_the_layouts_check(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(
        '[[obstacles]]\nname = "a"\nx = 0.5\ny = 0.0\n'
        '[[obstacles]]\nname = "b"\nx = 0.53\ny = 0.0\n'  # axes 0.03 m apart, 0.04 m needed
    )
    with pytest.raises(ConfigError, match=r"obstacles.b: overlaps the obstacle a: .* 0.030 m"):
        load_process_config(path)
    path.write_text(path.read_text().replace("0.53", "0.54"))  # touching: it loads
    names = [o.name for o in load_process_config(path).sim.scene.layout.obstacles]
    assert names == ["a", "b"]
