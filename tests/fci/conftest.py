"""The simulated robot for the ``fci`` tests: franky-sim in its own virtual environment.

franky-sim needs pinocchio 3 and haptwin pinocchio 4, so the robot runs as a separate
process from ``.venv-fci`` (or ``$HAPTWIN_FCI_PYTHON``), as a real Franka controller is
a separate machine. Without it (or without pylibfranka here) the tests skip and say how
to set it up; with ``HAPTWIN_REQUIRE_FCI=1`` (as ``.ci/run`` sets) they fail instead.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import pathlib
import signal
import subprocess
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
ROBOT_SCRIPT = pathlib.Path(__file__).with_name("franky_robot.py")
HOSTS = ("127.0.0.1", "127.0.0.2")
SETUP = (
    "python3 -m venv .venv-fci && .venv-fci/bin/pip install franky-sim pin==3.9.0 "
    "'cmeel-urdfdom<5' 'cmeel-tinyxml2<11'; and pip install -e '.[fr3]' here"
)


def _missing(why: str) -> None:
    message = f"{why}; to run the fci tests: {SETUP}"
    if os.environ.get("HAPTWIN_REQUIRE_FCI") == "1":
        pytest.fail(f"HAPTWIN_REQUIRE_FCI=1 but {message}", pytrace=False)
    pytest.skip(message)


def robot_python() -> pathlib.Path:
    return pathlib.Path(os.environ.get("HAPTWIN_FCI_PYTHON", ROOT / ".venv-fci" / "bin" / "python"))


@pytest.fixture(scope="session")
def fr3_library() -> None:
    """pylibfranka, the FR3 driver's library, is importable here (each lab allows
    running without real time itself: ``lab_steps.franky_lab``)."""
    if importlib.util.find_spec("pylibfranka") is None:
        _missing("pylibfranka is not installed")


@contextlib.contextmanager
def serving(hosts: tuple[str, ...]):
    """franky-sim serving one simulated FR3 at each of ``hosts``; yields its process and
    stops it (its whole process group) at the end."""
    python = robot_python()
    if not python.exists():
        _missing(f"no franky-sim environment at {python}")
    proc = subprocess.Popen(
        [str(python), str(ROBOT_SCRIPT), "--hosts", *hosts],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 90
        line = ""
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if line.startswith("READY") or proc.poll() is not None:
                break
        if not line.startswith("READY"):
            rest = proc.stdout.read() if proc.poll() is not None else ""
            _missing(f"franky-sim did not come up: {line}{rest}")
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)


@pytest.fixture(scope="package")
def robot(fr3_library):
    """Two simulated FR3s listening at 127.0.0.1 and 127.0.0.2; yields the process.

    One robot for the fci tests, each lab connecting anew as after a restart of haptwin;
    it stops after the last of them (it costs half a core while it serves).
    """
    with serving(HOSTS) as proc:
        yield proc
