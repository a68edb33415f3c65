"""The test-only lost commands: refused outside a test run, every k-th command lost."""

import json

import numpy as np
import pytest

from haptwin.control.dropped_commands import ENV, DroppingDriver, Drops, drops_from_env
from haptwin.control.scripted_hand import TEST_MARKER
from haptwin.errors import ConfigError


class _Robot:
    def __init__(self):
        self.received: list[np.ndarray] = []
        self.robot_time = 1.5

    def write(self, tau):
        self.received.append(np.array(tau, dtype=float))


def test_the_drops_are_refused_outside_a_test_run_and_checked():
    body = json.dumps({"role": "slave", "every": 3})
    with pytest.raises(ConfigError, match="tests only"):
        drops_from_env({ENV: body}, "slave")
    assert drops_from_env({ENV: body, TEST_MARKER: "x"}, "slave") == Drops("slave", 3)
    assert drops_from_env({ENV: body, TEST_MARKER: "x"}, "master") is None
    assert drops_from_env({}, "slave") is None
    for bad in ({"role": "slave", "every": 1}, {"role": "arm", "every": 3}, {"every": 3}):
        with pytest.raises(ConfigError):
            drops_from_env({ENV: json.dumps(bad), TEST_MARKER: "x"}, "slave")


def test_every_third_command_is_replaced_by_the_one_received_before():
    robot = _Robot()
    driver = DroppingDriver(robot, Drops("slave", 3))
    for k in range(1, 8):
        driver.write(np.full(7, float(k)))
    got = [float(t[0]) for t in robot.received]
    assert got == [1, 2, 2, 4, 5, 5, 7]  # the 3rd and 6th lost: the robot kept the one before
    assert driver.lost == 2 and driver.robot_time == 1.5  # the rest is the robot's
