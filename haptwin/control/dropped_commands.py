"""TEST ONLY: commands lost on their way to the robot, for protocol tests on franky-sim.

A real arm's network sometimes loses a command; the robot then keeps the last one it
received and reports it as ``tau_J_d``, the reference its torque-rate check compares
the next command with. franky-sim's loopback loses nothing, so with
``HAPTWIN_TEST_DROP_COMMANDS`` set (JSON: ``{"role": "slave", "every": 10}``) *and* a
test runner present (``PYTEST_CURRENT_TEST``, as for ``control.scripted_hand``), that
arm's process wraps its driver in a ``DroppingDriver``: every ``every``-th command is
replaced by the one the robot received before, as if it had been lost. Outside tests
the variable is refused: the arm process does not start.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from haptwin.control.scripted_hand import from_test_env
from haptwin.errors import ConfigError

#: The environment variable that says which arm loses which commands (JSON).
ENV = "HAPTWIN_TEST_DROP_COMMANDS"


@dataclass(frozen=True)
class Drops:
    """Which commands are lost: every ``every``-th one written to ``role``'s robot."""

    role: str
    every: int

    def __post_init__(self) -> None:
        if self.role not in ("master", "slave"):
            raise ConfigError(f"{ENV}.role", f"must be master or slave, got {self.role!r}")
        if not isinstance(self.every, int) or self.every < 2:
            raise ConfigError(
                f"{ENV}.every", f"must be a whole number of at least 2, got {self.every!r}"
            )


def drops_from_env(environ: Mapping[str, str], role: str) -> Drops | None:
    """The drops for ``role`` in ``environ``, None if none; ``ConfigError`` if set outside
    a test run or unparsable."""
    drops = from_test_env(environ, ENV, "drops", Drops)
    return drops if drops is not None and drops.role == role else None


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
