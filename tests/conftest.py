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


# Tests that need the machine to themselves form the xdist group ``ALONE``, which one
# worker runs after every other test has run (``tests/xdist_phases.py``): real-time timing
# checks, franky-sim at fixed loopback addresses, network namespaces, tests/chaos/
# (kills, stream load), and the browser tests, whose live console and software-rendering
# Chromium take 1.5 cores and ran 2.5 times slower beside another test. Every other module
# is a group of its own: its tests run in order on one worker, and its module-scoped
# fixtures (worlds) are built once.
ALONE_MARKERS = ("alone", "fci", "netns", "browser")


def _group(item: pytest.Item) -> str:
    if any(item.get_closest_marker(name) for name in ALONE_MARKERS):
        return ALONE
    return item.nodeid.split("::")[0]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # A module runs whole in one group (its module fixtures built once): ALONE if any of
    # its tests is.
    modules: dict[str, str] = {}
    for item in items:
        if _group(item) == ALONE:
            modules[item.nodeid.split("::")[0]] = ALONE
    for item in items:
        module = item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group(modules.get(module, module)))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """``--dist loadgroup`` in two phases: in parallel, then ``ALONE`` on one worker."""
    if config.getvalue("dist") == "loadgroup":
        return PhasedScheduling(config, log)
    return None
