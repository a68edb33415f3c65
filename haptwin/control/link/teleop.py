"""Both sides and the link composed into one teleoperation tick (ARCHITECTURE's data flow)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.master_side import MasterOutput, MasterSide
from haptwin.control.arm.slave_side import SlaveOutput, SlaveSide
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.layout import INDEX
from haptwin.control.link.delay import DelayedChannel, LinkConfig, LinkStats, link_watchdog
from haptwin.control.link.packets import MasterPacket, SlavePacket
from haptwin.control.link.passivity import PassivityMode, make_port
from haptwin.control.model import ArmModel


@dataclass(frozen=True, slots=True)
class TickResult:
    """Both sides' outputs for one tick."""

    master: MasterOutput
    slave: SlaveOutput


class Teleoperation:
    """Master side, slave side and the link between them.

    Per tick: each side publishes its packet, then each side steps with the latest
    packet from the other (so with zero delay each sees the other's state of this tick).

    Args:
        master_model, slave_model: the arms' models.
        config: the coupling.
        dt: tick length [s].
        obstacles: obstacle centres [m], (N, 3), slave base frame.
        link: the link's impairments (none when ``None``); with a delay, each side's
            watchdog counts from the worst delay the link delivers (``link_watchdog``).
        passivity: the energy accounting both sides run (``control.link.passivity``).
    """

    def __init__(
        self,
        master_model: ArmModel,
        slave_model: ArmModel,
        config: CouplingConfig,
        dt: float,
        obstacles: np.ndarray = (),
        link: LinkConfig | None = None,
        passivity: PassivityMode | str = PassivityMode.OFF,
    ) -> None:
        self.passivity = PassivityMode.parse(passivity)
        link = link or LinkConfig()
        if link.worst_delay_s > 0:
            watchdog = link_watchdog(config.safety.watchdog_s, link)
            safety = dataclasses.replace(config.safety, watchdog_s=watchdog)
            config = dataclasses.replace(config, safety=safety)
        self.config = config
        self.link = link
        self.master = MasterSide(master_model, config, dt, obstacles)
        self.slave = SlaveSide(slave_model, config, dt)
        rate = config.safety.limits.rate_max
        self.master.set_port(make_port(self.passivity, dt, rate, master=True))
        self.slave.set_port(make_port(self.passivity, dt, rate))
        self.to_slave: DelayedChannel[MasterPacket] = link.channel(dt, 0)
        self.to_master: DelayedChannel[SlavePacket] = link.channel(dt, 1)

    def link_outage(self, seconds: float) -> None:
        """Both directions deliver nothing for ``seconds`` [s], then carry on: the
        sides' watchdogs latch ``stale_packet`` (a fault drill, ``cmd.LinkOutage``)."""
        ticks = round(seconds / self.to_slave.dt)
        self.to_slave.outage(ticks)
        self.to_master.outage(ticks)

    def tick(self, master_state: ArmState, slave_state: ArmState, now: float) -> TickResult:
        """Exchange packets and compute both commands for time ``now`` [s]."""
        self.to_slave.send(self.master.packet(master_state))
        self.to_master.send(self.slave.packet(slave_state))
        master = self.master.step(master_state, self.to_master.latest(), now)
        slave = self.slave.step(slave_state, self.to_slave.latest(), now)
        return TickResult(master=master, slave=slave)

    def write_link_telemetry(self, row: np.ndarray) -> None:
        """Fill the row's link columns (what each side's receiver measured) and, with
        passivity on, each port's observed and dissipated energy."""
        for stats, side in ((self.to_master.stats, "m"), (self.to_slave.stats, "s")):
            _write_stats(row, stats, side)
        for port, side in ((self.master.port, "m"), (self.slave.port, "s")):
            if port is not None:
                row[_OBSERVED[side] : _OBSERVED[side] + 7] = port.observed
                row[_DISSIPATED[side] : _DISSIPATED[side] + 7] = port.dissipated

    def estop(self) -> None:
        """Latch the e-stop on both sides."""
        self.master.safety.estop()
        self.slave.safety.estop()

    def reset_faults(self) -> None:
        """Clear latched faults on both sides (after the operator has checked the arms)."""
        self.master.safety.reset()
        self.slave.safety.reset()


def _write_stats(row: np.ndarray, stats: LinkStats, side: str) -> None:
    row[_LINK[side]] = stats.delay_s
    row[_LINK[side] + 1] = stats.jitter_s
    row[_LINK[side] + 2] = stats.loss


_LINK = {"m": INDEX["link_delay_m"], "s": INDEX["link_delay_s"]}
_OBSERVED = {"m": INDEX["energy_obs_m"], "s": INDEX["energy_obs_s"]}
_DISSIPATED = {"m": INDEX["energy_diss_m"], "s": INDEX["energy_diss_s"]}
assert INDEX["link_loss_m"] == _LINK["m"] + 2 and INDEX["link_loss_s"] == _LINK["s"] + 2
