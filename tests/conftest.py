"""Shared fixtures: simulated worlds are costly to build, so tests share them per module."""

from __future__ import annotations

import numpy as np
import pytest

from haptwin.sim.sensor import SensorConfig
from haptwin.sim.world import SimConfig, TwinWorld
from tests.xdist_phases import ALONE, PhasedScheduling


@pytest.fixture(scope="module")
def ideal_world() -> TwinWorld:
    """A world with perfect torque sensors, reset before each use by the test."""
    return TwinWorld(SimConfig(sensor=SensorConfig.ideal()))


@pytest.fixture
def world(ideal_world: TwinWorld) -> TwinWorld:
    """``ideal_world`` freshly reset to the neutral pose."""
    ideal_world.reset()
    return ideal_world


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


# Tests that need the machine to themselves (real-time timing checks, franky-sim at fixed
# loopback addresses, network namespaces, the chaos suite) form the xdist group
# ``ALONE``, which one worker runs after every other test has run
# (``tests/xdist_phases.py``). The browser tests are one group (one console and one
# Chromium at a time). Every other module is a group of its own: its tests run in order
# on one worker, and its module-scoped fixtures (worlds) are built once.
ALONE_MARKERS = ("alone", "fci", "netns", "chaos")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if any(item.get_closest_marker(name) for name in ALONE_MARKERS):
            item.add_marker(pytest.mark.xdist_group(ALONE))
        elif item.get_closest_marker("browser"):
            item.add_marker(pytest.mark.xdist_group("browser"))
        else:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """``--dist loadgroup`` in two phases: in parallel, then ``ALONE`` on one worker."""
    if config.getvalue("dist") == "loadgroup":
        return PhasedScheduling(config, log)
    return None
