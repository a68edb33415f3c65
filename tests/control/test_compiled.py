"""The compiled kernels load with a loop's parts, and only there (``control.laws.compiled``)."""

import subprocess
import sys

import pytest

KERNELS = "haptwin.control.laws.kernels"
CHECK = "import sys; {setup}; print('numba' in sys.modules, '" + KERNELS + "' in sys.modules)"


def _loaded(setup: str) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", CHECK.format(setup=setup)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout.strip()


def test_the_console_and_the_command_line_do_not_import_numba():
    setup = (
        "import haptwin.cli.main, haptwin.cli.up, haptwin.server.app, "
        "haptwin.runtime.supervisor, haptwin.study.recording.finalize_worker"
    )
    assert _loaded(setup) == "False False"


@pytest.mark.parametrize(
    "setup",
    [
        "from haptwin.control.config import SafetyConfig; "
        "from haptwin.control.arm.safety import SafetyStage; SafetyStage(SafetyConfig(), 0.001)",
        "from haptwin.control.config import KalmanNoise; "
        "from haptwin.control.laws.torque_filter import TorqueKalmanFilter; "
        "TorqueKalmanFilter(KalmanNoise(), 0.001)",
        "from haptwin.control.drivers.coriolis import CoriolisFeed; CoriolisFeed()",
    ],
    ids=["safety stage", "torque filter", "coriolis feed"],
)
def test_a_loop_part_loads_the_kernels_when_it_is_built_before_any_tick(setup):
    assert _loaded(setup) == "True True"
