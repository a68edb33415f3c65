"""Commands lost on their way to the robot, for protocol tests on franky-sim.

A real arm's network sometimes loses a command; the robot then keeps the last one it
received and reports it as ``tau_J_d``, the reference its torque-rate check compares
the next command with. franky-sim's loopback loses nothing, so a test that gives the
lab's supervisor an ``ArmWraps`` with ``Drops("slave", 10)`` (``tests.helpers.arm_wraps``)
has that arm's process wrap its driver in a ``DroppingDriver``: every ``every``-th
command is replaced by the one the robot received before, as if it had been lost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haptwin.errors import ConfigError


@dataclass(frozen=True)
class Drops:
    """Which commands are lost: every ``every``-th one written to ``role``'s robot."""

    role: str
    every: int

    def __post_init__(self) -> None:
        if self.role not in ("master", "slave"):
            raise ConfigError("drops.role", f"must be master or slave, got {self.role!r}")
        if not isinstance(self.every, int) or self.every < 2:
            raise ConfigError(
                "drops.every", f"must be a whole number of at least 2, got {self.every!r}"
            )


class DroppingDriver:
    """A driver whose every ``drops.every``-th command is lost (see the module); every
    other attribute is the wrapped driver's."""

    def __init__(self, driver, drops: Drops) -> None:
        self._driver = driver
        self.drops = drops
        self.written = 0
        self.lost = 0
        self._received: np.ndarray | None = None  # what the robot got last

    def __getattr__(self, name: str):
        return getattr(self._driver, name)

    def write(self, tau: np.ndarray) -> None:
        """Send ``tau``, or, for a lost one, what the robot received before."""
        self.written += 1
        if self._received is not None and self.written % self.drops.every == 0:
            self.lost += 1
            self._driver.write(self._received)
            return
        self._received = np.array(tau, dtype=float)
        self._driver.write(tau)
