"""Both sides and the link composed into one teleoperation tick (ARCHITECTURE's data flow)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haptwin.control.arm_state import ArmState
from haptwin.control.config import CouplingConfig
from haptwin.control.link import DelayedChannel
from haptwin.control.master_side import MasterOutput, MasterSide
from haptwin.control.model import ArmModel
from haptwin.control.packets import MasterPacket, SlavePacket
from haptwin.control.slave_side import SlaveOutput, SlaveSide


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
        delay_ticks: one-way link delay in ticks.
    """

    def __init__(
        self,
        master_model: ArmModel,
        slave_model: ArmModel,
        config: CouplingConfig,
        dt: float,
        obstacles: np.ndarray = (),
        delay_ticks: int = 0,
    ) -> None:
        self.config = config
        self.master = MasterSide(master_model, config, dt, obstacles)
        self.slave = SlaveSide(slave_model, config, dt)
        self.to_slave: DelayedChannel[MasterPacket] = DelayedChannel(delay_ticks)
        self.to_master: DelayedChannel[SlavePacket] = DelayedChannel(delay_ticks)

    def tick(self, master_state: ArmState, slave_state: ArmState, now: float) -> TickResult:
        """Exchange packets and compute both commands for time ``now`` [s]."""
        self.to_slave.send(self.master.packet(master_state))
        self.to_master.send(self.slave.packet(slave_state))
        master = self.master.step(master_state, self.to_master.latest(), now)
        slave = self.slave.step(slave_state, self.to_slave.latest(), now)
        return TickResult(master=master, slave=slave)

    def estop(self) -> None:
        """Latch the e-stop on both sides."""
        self.master.safety.estop()
        self.slave.safety.estop()

    def reset_faults(self) -> None:
        """Clear latched faults on both sides (after the operator has checked the arms)."""
        self.master.safety.reset()
        self.slave.safety.reset()
