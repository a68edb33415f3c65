"""Shared fixtures: simulated worlds are costly to build, so tests share them per module."""

from __future__ import annotations

import numpy as np
import pytest

from haptwin.sim.sensor import SensorConfig
from haptwin.sim.world import SimConfig, TwinWorld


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


# Tests that need the machine's real time or a fixed resource (franky-sim serves at fixed
# loopback addresses, the network-namespace test names its namespaces, the browser tests
# drive Chromium against a live control process) run in one xdist group: one worker runs
# them one after another while the other worker takes the simulation tests. Every other
# module is a group of its own: its tests run in order on one worker, and its
# module-scoped fixtures (worlds, live control processes) are built once.
SERIAL_MARKERS = ("fci", "netns", "browser")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if any(item.get_closest_marker(name) for name in SERIAL_MARKERS):
            item.add_marker(pytest.mark.xdist_group("realtime"))
        else:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
