"""The shared-memory link between the two arm processes of a lab, and the console's word.

With real arms each arm runs in its own process at its robot's 1 kHz clock (pylibfranka
holds the GIL while it waits for the robot). Each process publishes one record per tick
in its own slot: what the other side's packet needs (time, q, dq, τ_ext, x) and what the
console and the other side watch (phase, faults, errors, mode, command success rate).
A record is written under a sequence lock: the writer makes the slot's counter odd,
writes, makes it even; a reader copies and retries when the counter was odd or moved.
No system call, no allocation on the writer's side.

The header carries the console's words to both arms: an e-stop count, a reset count
(an explicit operator recovery), a count of confirmations of start-up motions with the
motion last confirmed, a shutdown flag and the console's heartbeat. The arms
act on a change of count, so a word is never lost and never acted on twice.

Times are ``time.monotonic()`` [s], one clock for every process on the machine. The
age of the other side's record is counted by the reader in its own ticks (``tick``
not moving), see ``control.arm.arm_loop``.
"""

from __future__ import annotations

import enum
from multiprocessing import shared_memory

import numpy as np

from haptwin.control.ipc import obstacle_record
from haptwin.control.ipc.segment import HeaderedSegment, HeaderWord
from haptwin.errors import HaptwinError

MAGIC = 0x4C41424C  # "LABL"
VERSION = 12
ROLES = ("master", "slave")

#: (name, width) of a side's record, in order.
RECORD_FIELDS: tuple[tuple[str, int], ...] = (
    ("time", 1),  # monotonic time of the state [s]
    ("tick", 1),  # ticks since the arm process started
    ("phase", 1),  # Phase code
    ("q", 7),
    ("dq", 7),
    ("tau_J", 7),
    ("tau_ext", 7),  # τ_J − g(q) [N·m]
    ("x", 3),  # end-effector position, own base frame [m]
    ("tau_cmd", 7),  # the command that left the process [N·m]
    ("faults", 1),  # FAULT_BITS mask
    ("errors", 1),  # ERROR_BITS mask
    ("mode", 1),  # index in ARM_MODES
    ("success_rate", 1),  # control_command_success_rate
    ("resets_seen", 1),  # the console's reset count this side has acted on
    ("rate_hz", 1),  # ticks per second over the last second
    ("robot_time", 1),  # the robot's own clock [s] (libfranka RobotState.time), 0 if none
    ("recovering", 1),  # 1 from a reset until this arm's error recovery has run
    ("awaiting", 1),  # Motion code of the start-up motion waiting for the console's word
    ("noise_r", 7),  # this arm's sensor variance at rest [(N·m)²] (KalmanNoise), 0: none
    ("noise_q", 7),  # the filter's process density for it [(N·m)²/s³]
    ("tau_J_d", 7),  # the last command the robot received, as it reports it [N·m]
    ("link_delay", 1),  # the network link as this arm received it (net_peer): delay [s],
    ("link_jitter", 1),  # its jitter [s]
    ("link_loss", 1),  # and the fraction lost; 0 over shared memory
    # passivity (control.link.passivity), zeros when off: what this arm's port tells the other
    # (its cumulative energy, the packet's ``energy``), its observed energy and what its
    # controller dissipated [J]
    ("energy_out", 7),
    ("energy_obs", 7),
    ("energy_diss", 7),
    ("saturation", 1),  # the slave: Saturation bits of its reference this tick
    ("saturation_count", 1),  # the slave: ticks it saturated since its process started
    ("link_refused", 4),  # the messages it refused, by layout.LINK_REFUSALS reason
    # the master: the task's obstacles as its console last edited them, for the slave's
    # keep-out (control.ipc.obstacle_record); the layout's version + 1, 0: none carried
    ("layout_version", 1),
    ("obstacles", obstacle_record.WIDTH),
    # the slave: its task as its simulated world shows it (arm_record.write_task): peg
    # tip, puck, puck hole bottom [m], slave base frame, and the contact force on the
    # slave [N], what the simulated operator sees (``task.plan.TaskView``); NaN on a
    # real slave, whose task nothing measures
    ("task", 9),
    ("contact", 1),
    # simulated arms (sim.lab_arm): the master's count of a trial's starts that placed
    # the arms at the neutral pose, and the count the slave has followed
    ("placements", 1),
    # the link emulated over shared memory as the master's console last set it
    # (``cmd.SetLink``): its count of settings (0: as the arm processes started), one-way
    # delay and jitter [s], loss, and the index of the passivity mode in
    # ``passivity.PassivityMode``; the slave's: the count it has taken
    ("link_set", 5),
    # the link outage drill (``cmd.LinkOutage``): the master's count of drills (0: none
    # since its process started) and the last one's length [s]; the slave's: the count
    # it has followed (``runtime.link_setting``)
    ("outage", 2),
    # a simulated arm's world (sim.lab_arm): −Jᵀ f of the hands and contacts on this arm,
    # and τ_J − g of a noiseless sensor on a perfectly modelled arm [N·m]; zero on a real
    # arm, whose true external torque nothing measures
    ("tau_ext_true", 7),
    ("tau_ext_ideal", 7),
)
RECORD_WIDTH = sum(w for _, w in RECORD_FIELDS)
#: The record's fields that each arm's columns of the telemetry row and of a trial's
#: Parquet log carry, by the arms that have them: ``<name>_m`` and ``<name>_s``, of the
#: record's width (``ipc.layout.FIELDS`` takes its widths from here, and
#: ``runtime.lab_telemetry.fill_row`` copies them).
ROW_FIELDS: dict[str, tuple[str, ...]] = {
    **dict.fromkeys(
        ("q", "dq", "tau_J", "tau_ext", "x", "tau_cmd", "faults", "errors", "phase"),
        ("m", "s"),
    ),
    **dict.fromkeys(("awaiting", "tau_J_d", "energy_obs", "energy_diss"), ("m", "s")),
    **dict.fromkeys(("link_delay", "link_jitter", "link_loss", "link_refused"), ("m", "s")),
    **dict.fromkeys(("saturation", "saturation_count"), ("s",)),
    **dict.fromkeys(("tau_ext_true", "tau_ext_ideal"), ("m", "s")),
}
_starts = np.cumsum([0] + [w for _, w in RECORD_FIELDS]).tolist()
#: Where each record field is: an index for a scalar, a slice for a vector.
RECORD: dict[str, int | slice] = {
    name: a if w == 1 else slice(a, a + w)
    for (name, w), a in zip(RECORD_FIELDS, _starts, strict=False)
}

# int header: magic, version, estops, resets, shutdown, then per side seq, pid, then the
# confirmations count and the motion last confirmed
_MAGIC, _VERSION, _ESTOPS, _RESETS, _SHUTDOWN = range(5)
_SEQ = {"master": 5, "slave": 6}
_PID = {"master": 7, "slave": 8}
_CONFIRMS, _CONFIRMED = 9, 10
_INTS = 16
_FLOATS = 4  # heartbeat (segment.HEARTBEAT_SLOT), spare


class Phase(enum.IntEnum):
    """Where an arm process stands in the start-up sequence (``phase`` field)."""

    CONNECTING = 0  # connecting and checking the arm
    TO_NEUTRAL = 1  # moving to the neutral pose
    AT_NEUTRAL = 2  # at the neutral pose, waiting for the other arm
    ALIGN = 3  # slave converging slowly to the master, master holding
    COUPLED = 4  # teleoperation
    FAILED = 5  # the start-up checks failed; the process exits

    @property
    def label(self) -> str:
        return self.name.lower()


class Motion(enum.IntEnum):
    """A start-up motion that waits for the console's confirmation (``awaiting`` field):
    the operator's hands are off the master and someone stands by the stop."""

    NONE = 0
    APPROACH = 1  # both arms: to the neutral pose (the slave: to above the start hole)
    DESCEND = 2  # the slave: straight down into the start hole
    ALIGN = 3  # the slave: its slow walk to the master's pose, then coupling
    RESUME = 4  # the master: its move to the neutral pose again, after a push paused it

    @property
    def label(self) -> str:
        return self.name.lower()

    @classmethod
    def parse(cls, label: str) -> Motion:
        """The motion named ``label``; ``ConfigError`` naming the valid ones otherwise."""
        from haptwin.errors import ConfigError

        names = [m.label for m in cls if m is not cls.NONE]
        if label not in names:
            raise ConfigError("phase", f"unknown motion {label!r}; valid: {names}")
        return cls[label.upper()]


class LinkError(HaptwinError):
    """The shared-memory link is missing or of another version."""


class LabLink(HeaderedSegment):
    """A mapped link; ``create`` it (console side) or ``attach`` to it (arm processes)."""

    KIND, MISSING = "lab link", LinkError

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        super().__init__(shm, owner, _INTS, _FLOATS)
        if self._int[_MAGIC] != MAGIC:
            raise LinkError(f"shared memory {shm.name} is not a haptwin lab link v{VERSION}")
        if self._int[_VERSION] != VERSION:
            raise LinkError(
                f"shared memory {shm.name} is a haptwin lab link v{int(self._int[_VERSION])}; "
                f"this haptwin reads v{VERSION}: run the same haptwin on both sides"
            )
        offset = 8 * (_INTS + _FLOATS)
        self._records = {
            role: np.ndarray(
                (RECORD_WIDTH,),
                dtype=np.float64,
                buffer=shm.buf,
                offset=offset + 8 * i * RECORD_WIDTH,
            )
            for i, role in enumerate(ROLES)
        }

    @classmethod
    def create(cls, name: str | None = None) -> LabLink:
        """A new, zeroed link."""
        size = 8 * (_INTS + _FLOATS + 2 * RECORD_WIDTH)
        shm = shared_memory.SharedMemory(name=name, create=True, size=size)
        np.ndarray((size // 8,), dtype=np.int64, buffer=shm.buf)[:] = 0
        header = np.ndarray((_INTS,), dtype=np.int64, buffer=shm.buf)
        header[_MAGIC], header[_VERSION] = MAGIC, VERSION
        return cls(shm, owner=True)

    # -- records ---------------------------------------------------------------------

    def publish(self, role: str, record: np.ndarray) -> None:
        """Write ``role``'s record (RECORD_WIDTH,) under the sequence lock."""
        seq = _SEQ[role]
        self._int[seq] += 1  # odd: writing
        self._records[role][:] = record
        self._int[seq] += 1  # even: consistent

    def read(self, role: str, out: np.ndarray | None = None, tries: int = 100) -> np.ndarray | None:
        """A consistent copy of ``role``'s record, or ``None`` before its first publish
        (or if the writer kept it busy for ``tries`` attempts)."""
        seq = _SEQ[role]
        buf = np.empty(RECORD_WIDTH) if out is None else out
        for _ in range(tries):
            before = int(self._int[seq])
            if before == 0:
                return None
            if before % 2:
                continue
            buf[:] = self._records[role]
            if int(self._int[seq]) == before:
                return buf
        return None

    def set_pid(self, role: str, pid: int) -> None:
        self._int[_PID[role]] = pid

    def pid(self, role: str) -> int:
        return int(self._int[_PID[role]])

    # -- the console's words ---------------------------------------------------------

    def estop(self) -> None:
        """Ask both arms for a latched damped stop."""
        self._int[_ESTOPS] += 1

    def request_reset(self) -> None:
        """Ask both arms to recover and start aligning again (explicit operator command)."""
        self._int[_RESETS] += 1

    def request_shutdown(self) -> None:
        """Ask both arms to stop and their processes to exit."""
        self._int[_SHUTDOWN] = 1

    def confirm(self, motion: Motion) -> None:
        """The console confirms ``motion``: an arm waiting for it starts it."""
        self._int[_CONFIRMED] = int(motion)
        self._int[_CONFIRMS] += 1

    confirms = HeaderWord(_CONFIRMS, doc="Confirmations the console gave.")
    confirmed = HeaderWord(_CONFIRMED, Motion, doc="The motion of the last confirmation.")
    estops = HeaderWord(_ESTOPS, doc="E-stops the console asked for.")
    resets = HeaderWord(_RESETS, doc="Resets the console asked for.")
    shutdown = HeaderWord(_SHUTDOWN, bool, doc="Whether the console asked both arms to stop.")

    def close(self) -> None:
        """Unmap; the owner also removes the segment."""
        self._records = {}
        self._release()
