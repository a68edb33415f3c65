"""The link emulated between two arm processes that share memory, set live.

``haptwin up --delay-ms`` starts the arm processes on a delay, jitter and loss that each
arm's receiving end emulates (``control.link.delay.DelayedReceiver``). The console's
network-link panel (``cmd.SetLink``) sets another while they run: the master takes it
from its console, the slave from the master's record (``link_set``: the count of
settings, the delay, jitter and loss, the passivity mode), through the link as it was
until then. Each arm then runs a passivity port anew, with the watchdog the new link
needs, and aligns again from where it stands, its latched faults kept, as the
simulation's arms do (``SimSession.rebuild_steps``). A port takes the other arm's
energy only from records of the same setting (``ArmLoop.set_link``), so that neither
account starts with the other's old total. Over the network link the delay is the
network's: ``LabCommands`` refuses the command.

The link outage drill (``cmd.LinkOutage``) acts at the same boundary, on every carrier:
for its length each arm's receiving end delivers nothing new, its records in flight
lost, as a cable pulled and plugged back in. The master takes it from its console, the
slave from the master's record (``outage``: the count of drills and the last one's
length) as it reaches the slave's host, not through the link's emulated delay: both
ends go dark at once, as the simulation's two directions do (``ArmPair.link_outage``).
Each arm's watchdog then latches ``stale_packet``; a reset couples them again.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.arm_state import ArmState
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.lab_link import RECORD
from haptwin.control.link.delay import DelayedReceiver, LinkConfig
from haptwin.control.link.passivity import PassivityMode

#: The passivity modes by their index in a record's ``link_set``.
MODES = tuple(PassivityMode)
_LINK_SET = RECORD["link_set"]
_OUTAGE = RECORD["outage"]
#: The tick [s] that the outage drill counts its length in (the arms' 1 kHz).
_DT = 0.001


def emulated(link: LinkConfig | None) -> LinkConfig | None:
    """``link`` if it delays, jitters or loses anything, else ``None``."""
    if link is None or link == LinkConfig(seed=link.seed):
        return None
    return link


class LinkSetting:
    """This arm's side of the link emulated over the shared memory.

    Args:
        role: ``"master"`` or ``"slave"``.
        link: the link the processes started on (``None``: none emulated).
        passivity: the passivity mode they started with.
        watchdog: the stale-packet watchdog [s] over an emulated link (``None``: none).
        loop: this arm's loop, which runs each new setting's passivity and watchdog.
    """

    def __init__(
        self,
        role: str,
        link: LinkConfig | None,
        passivity: PassivityMode | str,
        watchdog: Callable[[LinkConfig | None], float],
        loop: ArmLoop,
    ) -> None:
        self.role, self.watchdog, self.loop = role, watchdog, loop
        #: this arm's receiving end (``None``: the records pass as they are)
        self.receiver = self._receiver(emulated(link))
        self.seed = 0 if link is None else link.seed
        #: the record's ``link_set``: count, delay [s], jitter [s], loss, mode index
        self.row = np.zeros(5)
        self.row[1:] = _row(link, PassivityMode.parse(passivity))
        #: the record's ``outage``: the count of drills (the slave: followed), the length [s]
        self.outage = np.zeros(2)
        self._outages_seen: float | None = None  # the slave: until the master's first record
        self._dark = 0  # ticks left of the drill
        self._frozen: np.ndarray | None = None  # what stays delivered while dark

    def _receiver(self, link: LinkConfig | None) -> DelayedReceiver | None:
        if link is None:
            return None
        return DelayedReceiver(link, 0.001, 0 if self.role == "slave" else 1)

    def set(self, command: cmd.SetLink, state: ArmState) -> dict:
        """The master: ``command``'s link from this tick on (checked by ``LabCommands``);
        the reply's data."""
        link = command.link_config(self.seed)
        mode = PassivityMode.parse(command.passivity)
        self._take(link, mode, state, int(self.row[0]) + 1)
        return {"link": {**link.settings(), "passivity": mode.value}}

    def follow(self, master: np.ndarray, state: ArmState) -> None:
        """The slave: the setting of the ``master``'s record, if it is not this arm's."""
        theirs = master[_LINK_SET]
        if theirs[0] != self.row[0]:  # a master started again starts from 0
            delay, jitter, loss, mode = (float(v) for v in theirs[1:])
            link = LinkConfig(delay, jitter, loss, self.seed)
            self._take(link, MODES[int(mode)], state, int(theirs[0]))

    def drill(self, seconds: float) -> dict:
        """The master: nothing delivered for ``seconds`` (``cmd.LinkOutage``, checked
        there), from this tick on, on both ends; the reply's data."""
        self.outage[:] = (self.outage[0] + 1, seconds)
        self._go_dark(seconds)
        return {"outage_s": seconds}

    def deliver(self, peer: np.ndarray | None) -> np.ndarray | None:
        """The other arm's record as this arm's end of the link delivers it this tick:
        ``peer`` is the carrier's newest (``None`` before the first), through the emulated
        delay, jitter and loss if any; during a drill, the last record delivered before
        it, which ages (``ArmLoop``'s watchdog). The slave follows the master's drills."""
        if peer is not None and self.role == "slave":
            count, seconds = (float(v) for v in peer[_OUTAGE])
            if self._outages_seen is None:  # the first record: in step with the master
                self._outages_seen = count
            elif count != self._outages_seen:  # a new drill, or a master started again
                self._outages_seen = count
                self.outage[:] = (count, seconds)
                if count > 0 and seconds > 0:
                    self._go_dark(seconds)
        if self._dark:
            self._dark -= 1
            if self._frozen is None and peer is not None and self.receiver is None:
                self._frozen = peer.copy()  # records pass as they are: this tick's
            return self._frozen
        if self.receiver is not None:
            peer = self.receiver.receive(peer)
        return peer

    def _go_dark(self, seconds: float) -> None:
        self._dark = max(round(seconds / _DT), 1)
        self._frozen = None
        if self.receiver is not None:  # the last delivered stays; what is in flight is lost
            channel = self.receiver.channel
            self._frozen = channel.latest()
            channel.outage(0)

    def _take(self, link: LinkConfig, mode: PassivityMode, state: ArmState, count: int) -> None:
        self.receiver = self._receiver(emulated(link))
        self.loop.set_link(mode, self.watchdog(emulated(link)), state, count)
        self.row[0] = count
        self.row[1:] = _row(link, mode)


def _row(link: LinkConfig | None, mode: PassivityMode) -> list[float]:
    link = link or LinkConfig()
    return [link.delay_s, link.jitter_s, link.loss, MODES.index(mode)]
