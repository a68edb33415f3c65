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
