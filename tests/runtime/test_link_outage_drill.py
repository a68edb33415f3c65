"""The link outage drill between a lab's arm processes (``LinkSetting.drill`` and
``deliver``): each end delivers nothing new for the drill's length, on every carrier."""

from __future__ import annotations

import numpy as np
import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH
from haptwin.control.ipc.refusal import CommandRefused
from haptwin.control.link.delay import LinkConfig
from haptwin.runtime.link_setting import LinkSetting


def _record(tick: int, outage: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    record = np.zeros(RECORD_WIDTH)
    record[RECORD["tick"]] = tick
    record[RECORD["outage"]] = outage
    return record


def _setting(role: str, link: LinkConfig | None = None) -> LinkSetting:
    return LinkSetting(role, link, "off", lambda link: 0.02, loop=None)  # type: ignore[arg-type]


def _ticks(delivered: list[np.ndarray | None]) -> list[float | None]:
    return [None if d is None else float(d[RECORD["tick"]]) for d in delivered]


def test_the_master_s_drill_delivers_nothing_new_for_its_length_then_delivers_again():
    master = _setting("master")
    assert _ticks([master.deliver(_record(1))]) == [1.0]  # records pass as they are
    assert master.drill(0.003) == {"outage_s": 0.003}
    assert master.outage.tolist() == [1.0, 0.003]  # what its record tells the slave
    got = _ticks([master.deliver(_record(t)) for t in range(2, 7)])
    assert got == [2.0, 2.0, 2.0, 5.0, 6.0]  # dark for 3 ticks: the first stays, and ages


def test_the_slave_goes_dark_on_the_master_s_record_of_a_new_drill_only():
    slave = _setting("slave")
    # the first record puts it in step: a master's old drills are not replayed
    assert _ticks([slave.deliver(_record(1, (4.0, 2.0)))]) == [1.0]
    assert _ticks([slave.deliver(_record(2, (4.0, 2.0)))]) == [2.0]
    got = _ticks([slave.deliver(_record(t, (5.0, 0.002))) for t in range(3, 7)])
    assert got == [3.0, 3.0, 5.0, 6.0]
    assert slave.outage.tolist() == [5.0, 0.002]  # the drill it followed
    # a master started again counts from 0: no drill, nothing lost
    assert _ticks([slave.deliver(_record(t)) for t in (1, 2)]) == [1.0, 2.0]


def test_a_drill_over_an_emulated_delay_loses_what_is_in_flight():
    master = _setting("master", LinkConfig(delay_s=0.003))
    got = _ticks([master.deliver(_record(t)) for t in range(1, 6)])
    assert got == [None, None, None, 1.0, 2.0]  # 3 ticks late
    master.drill(0.002)
    got = _ticks([master.deliver(_record(t)) for t in range(6, 13)])
    # dark for 2 ticks on what was delivered; records 3 to 7 were in flight or sent in
    # the dark and are lost: the next to arrive is 8, 3 ticks after it was sent
    assert got == [2.0, 2.0, 2.0, 2.0, 2.0, 8.0, 9.0]


def test_the_lab_commands_start_the_drill_or_refuse_it(world):
    from haptwin.control.config import CouplingConfig
    from haptwin.control.link.teleop import Teleoperation
    from haptwin.runtime.lab_commands import LabCommands

    teleop = Teleoperation(
        world.master.model, world.slave.model, CouplingConfig(), world.timestep, ()
    )
    lab = LabCommands(teleop.master, world.layout)
    with pytest.raises(CommandRefused, match="no link outage drill"):
        lab.apply(cmd.LinkOutage(1.0))
    drills = []
    lab.outage = lambda seconds: drills.append(seconds) or {"outage_s": seconds}
    assert lab.apply(cmd.LinkOutage(1.5)) == {"outage_s": 1.5} and drills == [1.5]
