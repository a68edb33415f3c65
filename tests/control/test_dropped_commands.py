"""The test-only lost commands: checked, every k-th command lost."""

import numpy as np
import pytest

from haptwin.errors import ConfigError
from tests.helpers.dropped_commands import DroppingDriver, Drops


class _Robot:
    def __init__(self):
        self.received: list[np.ndarray] = []
        self.robot_time = 1.5

    def write(self, tau):
        self.received.append(np.array(tau, dtype=float))


def test_drops_of_an_unknown_arm_or_of_every_command_are_refused():
    for role, every, field in (("slave", 1, "every"), ("arm", 3, "role"), ("slave", 2.5, "every")):
        with pytest.raises(ConfigError, match=f"drops.{field}"):
            Drops(role, every)


def test_every_third_command_is_replaced_by_the_one_received_before():
    robot = _Robot()
    driver = DroppingDriver(robot, Drops("slave", 3))
    for k in range(1, 8):
        driver.write(np.full(7, float(k)))
    got = [float(t[0]) for t in robot.received]
    assert got == [1, 2, 2, 4, 5, 5, 7]  # the 3rd and 6th lost: the robot kept the one before
    assert driver.lost == 2 and driver.robot_time == 1.5  # the rest is the robot's
