"""What a test puts around a lab arm's driver (``ArmProcessConfig.wrap``).

``LabSupervisor(config, lab, wrap=ArmWraps(hand=..., drops=...))`` hands it to each arm
process, which calls it once the arm's start-up checks are done: lost commands next to
the robot (``dropped_commands``), the scripted hand outside them (``scripted_hand``), so
that what the hand writes can be lost too. An instance pickles, so it reaches the
spawned arm processes by value.
"""

from __future__ import annotations

from dataclasses import dataclass

from haptwin.control.drivers.base import ArmDriver
from haptwin.runtime.arm_process import LoopView
from tests.helpers.dropped_commands import DroppingDriver, Drops
from tests.helpers.scripted_hand import HandScript, ScriptedHandDriver


@dataclass(frozen=True)
class ArmWraps:
    """A scripted hand on the master and/or lost commands on one arm (``drops.role``)."""

    hand: HandScript | None = None
    drops: Drops | None = None

    def __call__(self, role: str, driver: ArmDriver, view: LoopView) -> ArmDriver:
        if self.drops is not None and self.drops.role == role:
            driver = DroppingDriver(driver, self.drops)
        if self.hand is not None and role == "master":
            driver = ScriptedHandDriver(driver, self.hand, view)
        return driver
