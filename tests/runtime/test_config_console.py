"""The config file's ``[console]`` table: the telemetry stream's client cap."""

import pytest

from haptwin.errors import ConfigError
from haptwin.runtime.config_file import STREAM_CLIENTS, load_process_config, load_settings


def test_the_stream_cap_defaults_to_16_and_a_file_sets_it(tmp_path):
    assert load_settings(None).stream_clients == STREAM_CLIENTS == 16
    path = tmp_path / "console.toml"
    path.write_text("seed = 2\n")
    assert load_settings(path).stream_clients == 16
    path.write_text("seed = 2\n[console]\nstream_clients = 50\n")
    settings = load_settings(path)
    assert settings.stream_clients == 50 and settings.sim.seed == 2


@pytest.mark.parametrize(
    "line, match",
    [
        ("stream_clients = 0", r"console.stream_clients: must be an integer in \[1, 1000\]"),
        ("stream_clients = 1001", "console.stream_clients"),
        ("stream_clients = true", "console.stream_clients"),
        ('stream_clients = "16"', "console.stream_clients"),
        ("stream_clients = 2.5", "console.stream_clients"),
        ("clients = 4", "unknown keys"),
    ],
)
def test_a_bad_console_table_is_refused_naming_the_key(tmp_path, line, match):
    path = tmp_path / "bad.toml"
    path.write_text(f"[console]\n{line}\n")
    with pytest.raises(ConfigError, match=match):
        load_settings(path)
    with pytest.raises(ConfigError, match=match):  # every command's reading refuses it
        load_process_config(path)
