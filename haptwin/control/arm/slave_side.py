"""The slave side: joint PD toward the master (§IV-A) on a saturated reference
(``control.laws.slave_saturation``: joint velocity, acceleration and contact force, as
franka_ros's teleoperation example bounds its follower), then the safety stage."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.safety import Fault, SafetyStage
from haptwin.control.config import CouplingConfig
from haptwin.control.laws.joint_pd import slave_tracking_torque
from haptwin.control.laws.slave_saturation import SlaveReference
from haptwin.control.laws.squash import squash
from haptwin.control.link.packets import MasterPacket, SlavePacket
from haptwin.control.link.passivity import EnergyPort
from haptwin.control.link.passivity_reference import TdpaReferencePort
from haptwin.control.model import ArmModel


@dataclass(slots=True)
class SlaveOutput:
    """One tick of the slave side, every stage kept for telemetry (read-only by convention).

    Attributes:
        tau: the command sent to the slave [N·m], (7,), after safety.
        pd: the PD torque before safety [N·m], (7,).
        faults: latched safety faults.
        saturation: what bounded the reference this tick (``Saturation`` bits, 0: none).
    """

    tau: np.ndarray
    pd: np.ndarray
    faults: tuple[Fault, ...]
    saturation: int = 0


class SlaveSide:
    """Computes the slave's command from its own state and the master's latest packet.

    Args:
        model: the slave's model (its gravity gives ``tau_ext`` for the master).
        config: coupling configuration (slave gains, safety).
        dt: tick length [s].
    """

    def __init__(self, model: ArmModel, config: CouplingConfig, dt: float) -> None:
        self.model = model
        self.dt = dt
        self._kp = np.asarray(config.slave.kp, dtype=float)
        self._kd = np.asarray(config.slave.kd, dtype=float)
        self._theta = config.torque.squash_threshold
        self.safety = SafetyStage(config.safety, dt)
        #: energy accounting between the PD and the safety stage, or on the reference
        #: (``set_port``)
        self.port: EnergyPort | TdpaReferencePort | None = None
        self._reference_port: TdpaReferencePort | None = None
        self._command_port: EnergyPort | None = None
        #: The master's reference under the slave's bounds.
        self.reference = SlaveReference(config.saturation, dt)

    def start(self) -> None:
        """Coupling engages (anew): the reference starts from the next packet, with no
        drift left from a passivity port's cuts (``TdpaReferencePort``)."""
        self.reference.reset()
        if self._reference_port is not None:
            self._reference_port.drift[:] = 0.0

    def set_port(self, port: EnergyPort | TdpaReferencePort | None) -> None:
        """Run ``port``'s passivity accounting on every command (``None``: none): on the
        PD's command, or, for a ``TdpaReferencePort``, on the reference it tracks."""
        self.port = port
        self._reference_port = port if isinstance(port, TdpaReferencePort) else None
        self._command_port = None if self._reference_port is not None else port

    def packet(self, state: ArmState) -> SlavePacket:
        """What the slave tells the master about itself this tick."""
        return SlavePacket(
            time=state.time,
            q=state.q,
            dq=state.dq,
            tau_ext=self.model.external_torque(state.q, state.tau_J),
            ee_position=state.ee_position,
            energy=None if self.port is None else self.port.outgoing,
            level=None if self.port is None else self.port.observed,
        )

    def step(self, state: ArmState, packet: MasterPacket | None, now: float) -> SlaveOutput:
        """The slave's command for this tick."""
        if packet is None:
            pd = np.zeros(7)
            age = None
        else:
            q = state.q
            tau_ext = self.model.external_torque(q, state.tau_J)
            q_ref, dq_ref = self.reference.step(
                q, packet.q, packet.dq, packet.time, tau_ext, self.model.jacobian(q)
            )
            if self._reference_port is not None:
                # the slave's torque on the world, as the coupling passes it on (eq. 6)
                push = squash(tau_ext, self._theta)
                q_ref, dq_ref = self._reference_port.reference(q_ref, dq_ref, push, packet.energy)
            pd = slave_tracking_torque(q, state.dq, q_ref, dq_ref, self._kp, self._kd)
            age = now - packet.time
        command = pd
        port = self._command_port
        if port is not None and packet is not None:
            command = port.shape(pd, state.dq, packet.energy)
        tau = self.safety.apply(command, state.dq, age, state.tau_J_d)
        if port is not None:
            port.account(tau, state.dq)
        flags = int(self.reference.flags) if packet is not None else 0
        return SlaveOutput(tau=tau, pd=pd, faults=self.safety.faults, saturation=flags)
