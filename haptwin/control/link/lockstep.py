"""The in-process lockstep carrier: two arm loops in one process, stepped in turn.

A simulated pair runs as a lab pair does (ros2_control's idea: simulation is one more
hardware): each simulated arm is a driver (``sim.driver.SimulatedFranka``) under its own
``ArmLoop``, and the two loops talk through the same record (``ipc.lab_link.RECORD``,
written by ``arm_record.fill_record``) that the lab's arm processes exchange over shared
memory (``ipc.lab_link``) or the network (``ipc.net_peer``). Here the record travels
through the link's two seeded delayed channels (``control.link.delay``: delay, jitter, loss),
so that batch trials and studies are deterministic.

Per tick: both records are written from this tick's states, sent, and each loop steps
with the newest record the other's channel has delivered, as an arm process does with
its lab link. With no delay each arm sees the other's state of this tick. Passivity is
each loop's own (its side's port, ``ArmLoop``'s ``passivity``); its energy travels in
the record (``energy_out``), as in the lab.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.arm_record import fill_record, write_layout
from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.master_side import MasterSide
from haptwin.control.arm.slave_side import SlaveSide
from haptwin.control.arm.startup import VerticalDescent
from haptwin.control.config import CouplingConfig
from haptwin.control.drivers.base import ArmDriver
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, Phase
from haptwin.control.ipc.layout import INDEX
from haptwin.control.lab_config import StartupConfig
from haptwin.control.link.delay import DelayedChannel, LinkConfig, LinkStats, link_watchdog
from haptwin.control.link.passivity import PassivityMode
from haptwin.task.layout import TaskLayout

_DELAY, _JITTER, _LOSS = RECORD["link_delay"], RECORD["link_jitter"], RECORD["link_loss"]


class ArmPair:
    """A master's and a slave's ``ArmLoop`` and the lockstep link between them.

    Args:
        master, slave: the two loops.
        link: the link's impairments (none when ``None``).
        dt: the tick [s].
        layout: the task's layout the master's record carries to the slave's keep-out.
    """

    def __init__(
        self,
        master: ArmLoop,
        slave: ArmLoop,
        link: LinkConfig | None,
        dt: float,
        layout: TaskLayout | None = None,
    ) -> None:
        self.master_loop, self.slave_loop = master, slave
        self.loops = (master, slave)
        for loop in self.loops:
            loop.private_peer = True  # each record is sent as a copy of its own
        self.link = link or LinkConfig()
        self.dt = dt
        self.to_slave: DelayedChannel[np.ndarray] = self.link.channel(dt, 0)
        self.to_master: DelayedChannel[np.ndarray] = self.link.channel(dt, 1)
        #: Each arm's record of the last tick (master's, slave's).
        self.records = (np.zeros(RECORD_WIDTH), np.zeros(RECORD_WIDTH))
        self._sent = [np.zeros(7), np.zeros(7)]
        self.ticks = 0
        self._layout = layout
        self._layout_version = 0

    @classmethod
    def build(
        cls,
        master: ArmDriver,
        slave: ArmDriver,
        coupling: CouplingConfig,
        startup: StartupConfig,
        neutral_q: np.ndarray,
        dt: float,
        layout: TaskLayout,
        link: LinkConfig | None = None,
        passivity: PassivityMode | str = PassivityMode.OFF,
        autoconfirm: bool = False,
        descent: VerticalDescent | None | str = "plan",
    ) -> ArmPair:
        """Both loops for ``coupling`` on ``link``: the master with the layout's obstacles
        (its virtual forces, eq. 1), the slave keeping clear of the layout; with a delay,
        each side's watchdog counts from the worst delay the link delivers. ``descent``:
        the slave's, when planned already (``ArmLoop``)."""
        link = link or LinkConfig()
        if link.worst_delay_s > 0:
            watchdog = link_watchdog(coupling.safety.watchdog_s, link)
            safety = dataclasses.replace(coupling.safety, watchdog_s=watchdog)
            coupling = dataclasses.replace(coupling, safety=safety)
        common = dict(dt=dt, passivity=passivity, autoconfirm=autoconfirm)
        master_loop = ArmLoop(
            "master", master, coupling, startup, neutral_q,
            obstacles=layout.obstacle_centres(), **common,
        )  # fmt: skip
        slave_loop = ArmLoop(
            "slave", slave, coupling, startup, neutral_q, layout=layout, descent=descent, **common
        )
        return cls(master_loop, slave_loop, link, dt, layout)

    # -- the sides -------------------------------------------------------------------

    @property
    def master(self) -> MasterSide:
        """The master's side (its laws: eqs. 1-6)."""
        side = self.master_loop.side
        assert isinstance(side, MasterSide)
        return side

    @property
    def slave(self) -> SlaveSide:
        """The slave's side (its joint PD, eq. 3's reference)."""
        side = self.slave_loop.side
        assert isinstance(side, SlaveSide)
        return side

    @property
    def coupled(self) -> bool:
        """True while the master's loop is coupled (its law commands the master)."""
        return self.master_loop.phase is Phase.COUPLED

    # -- operator words ----------------------------------------------------------------

    def estop(self) -> None:
        """Latch the e-stop on both arms."""
        for loop in self.loops:
            loop.estop()

    def set_layout(self, layout: TaskLayout, version: int) -> None:
        """The console's obstacles: the master's virtual forces at once; the slave's
        keep-out from the master's record, with the link's delay (``ArmLoop``)."""
        self.master.set_obstacles(layout.obstacle_centres())
        self._layout, self._layout_version = layout, version

    def link_outage(self, seconds: float) -> None:
        """Both directions deliver nothing for ``seconds`` [s], then carry on: the
        loops' watchdogs latch ``stale_packet`` (a fault drill, ``cmd.LinkOutage``)."""
        ticks = round(seconds / self.dt)
        self.to_slave.outage(ticks)
        self.to_master.outage(ticks)

    # -- per tick ----------------------------------------------------------------------

    def step(self, master: ArmState, slave: ArmState, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Exchange the records of ``master``'s and ``slave``'s states and step both loops
        for time ``now`` [s]; their commands [N·m], (7,) each, gravity excluded."""
        rm, rs = self.records
        fill_record(rm, self.master_loop, master, self._sent[0], self.ticks, 1.0 / self.dt)
        fill_record(rs, self.slave_loop, slave, self._sent[1], self.ticks, 1.0 / self.dt)
        if self._layout is not None:
            write_layout(rm, self._layout, self._layout_version)
        _write_stats(rm, self.to_master.stats)
        _write_stats(rs, self.to_slave.stats)
        self.to_slave.send(rm.copy())
        self.to_master.send(rs.copy())
        tau_m = self.master_loop.step(master, self.to_master.latest(), now)
        tau_s = self.slave_loop.step(slave, self.to_slave.latest(), now)
        self._sent[0], self._sent[1] = tau_m, tau_s
        rm[RECORD["tau_cmd"]], rs[RECORD["tau_cmd"]] = tau_m, tau_s
        self.ticks += 1
        return tau_m, tau_s

    def write_link_telemetry(self, row: np.ndarray) -> None:
        """Fill the row's link columns (what each arm's receiver measured) and, with
        passivity on, each port's observed and dissipated energy."""
        for stats, side in ((self.to_master.stats, "m"), (self.to_slave.stats, "s")):
            row[_LINK[side]] = stats.delay_s
            row[_LINK[side] + 1] = stats.jitter_s
            row[_LINK[side] + 2] = stats.loss
        for port, side in ((self.master.port, "m"), (self.slave.port, "s")):
            if port is not None:
                row[_OBSERVED[side] : _OBSERVED[side] + 7] = port.observed
                row[_DISSIPATED[side] : _DISSIPATED[side] + 7] = port.dissipated


def _write_stats(record: np.ndarray, stats: LinkStats) -> None:
    record[_DELAY] = stats.delay_s
    record[_JITTER] = stats.jitter_s
    record[_LOSS] = stats.loss


_LINK = {"m": INDEX["link_delay_m"], "s": INDEX["link_delay_s"]}
_OBSERVED = {"m": INDEX["energy_obs_m"], "s": INDEX["energy_obs_s"]}
_DISSIPATED = {"m": INDEX["energy_diss_m"], "s": INDEX["energy_diss_s"]}
assert INDEX["link_loss_m"] == _LINK["m"] + 2 and INDEX["link_loss_s"] == _LINK["s"] + 2
