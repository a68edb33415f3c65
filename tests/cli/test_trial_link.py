"""``haptwin trial``'s link flags: impossible impairments are refused before anything runs."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--loss", "0.7"], "link.loss"),
        (["--delay-ms", "-5"], "link.delay_s"),
        (["--jitter-ms", "300"], "link.jitter_s"),
    ],
)
def test_an_impossible_link_is_a_clear_error_and_writes_nothing(tmp_path, flags, message):
    proc = subprocess.run(
        [sys.executable, "-m", "haptwin.cli.main", "trial", "--condition", "torque"]
        + ["--out", str(tmp_path)]
        + flags,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert message in proc.stderr
    assert not any(tmp_path.iterdir())


def test_an_unknown_passivity_mode_is_refused_by_the_parser(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "haptwin.cli.main", "trial", "--condition", "torque"]
        + ["--out", str(tmp_path), "--passivity", "wave"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "--passivity" in proc.stderr
