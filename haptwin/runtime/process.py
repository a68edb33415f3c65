"""The control process: the 1 kHz loop that owns the arms.

Per tick: wait for the deadline (live) or not (batch), drain the command pipe, act on
a change of the ring's e-stop word (``TelemetryRing.estop``), run the session's tick
(read, both sides, safety, command, step), fill the loop-health
columns and publish the row to the telemetry ring. A ``Reset`` or ``StartTrial``
(``REBUILDS``) runs in steps of a few hundred µs, one after each tick's row, in its
slack; the commands behind it wait, and an E-STOP cancels it and acts at once.
Nothing here writes to disk or logs text per tick; the console reads the ring.

Safety around the loop: repeated overruns are counted (``overrun="report"``, the
default: the simulated arms come to no harm from a late tick), or with
``overrun="latch"`` latch ``overrun`` on both sides (damped stop, until the
operator's reset); a console whose heartbeat stops for
``server_timeout_s`` latches ``server_lost`` and the process exits ``exit_after_s``
later with the arms stopped. Every other way out ramps the arms into the damped stop
(e-stop latched, ``STOP_TICKS`` ticks) before the process exits: a ``Shutdown``
command, SIGINT or SIGTERM (``runtime.stop_signals``: Ctrl-C reaches this process
too), and a command pipe that breaks because the console is gone (``server_lost``).
A process started again after one was lost (``Resume``) starts in the damped stop,
with the old one's faults latched.
"""

from __future__ import annotations

import gc
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection

from haptwin.control.arm.console_watch import STARTUP_GRACE_S, ConsoleWatch
from haptwin.control.arm.safety import Fault
from haptwin.control.arm.stop_ramp import STOP_TICKS, StopRamp
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import INDEX
from haptwin.control.ipc.refusal import refusal
from haptwin.control.ipc.ring import ProcessState, TelemetryRing
from haptwin.control.link.delay import LinkConfig
from haptwin.control.link.passivity import PassivityMode, check_torque_delay
from haptwin.errors import ConfigError, HaptwinError
from haptwin.runtime.dedicated_core import DedicatedCore
from haptwin.runtime.pacing import (
    DEDICATED,
    LATCH,
    OVERRUN_POLICIES,
    PACING_MODES,
    REPORT,
    SHARED,
    Pacer,
)
from haptwin.runtime.realtime import (
    CpuLatencyRequest,
    fifo_priority,
    lock_memory,
    single_threaded_blas,
)
from haptwin.runtime.stop_signals import StopSignals
from haptwin.sim.world import SimConfig

#: Commands that rebuild the simulated session (its sides, the operator, the align
#: phase): run in steps after the ticks' rows, in the time left before each next
#: deadline, so that no tick waits for them (``SimSession.rebuild_steps``).
REBUILDS = (cmd.Reset, cmd.StartTrial, cmd.SetLink)


class _NotYet(Exception):  # noqa: N818 - a control-flow signal, not an error
    """A rebuild's step that was not its last (``control_main``)."""


@dataclass(frozen=True)
class ProcessConfig:
    """How the control process runs.

    Attributes:
        live: wall-clock 1 kHz (else batch: as fast as possible).
        realtime_priority: ask for SCHED_FIFO so that other processes cannot preempt the
            loop (needs privileges; without them the loop runs at normal priority and
            the supervisor's status says so).
        server_timeout_s: console heartbeat age [s] that counts as a dead console, or
            ``None`` to run without a console.
        exit_after_s: how long [s] after losing the console the process stays, arms
            stopped, before it exits.
        startup_grace_s: seconds from the loop's first tick in which a late console
            heartbeat is counted and reported (the supervisor's status), not latched: a
            console still starting on a busy machine (``control.arm.console_watch``).
        max_ticks: stop after this many ticks (benchmarks), or ``None``.
        spin_s: live pacing's spin window before each deadline [s]; ``None`` spins the
            whole wait (``runtime.pacing``). A SCHED_FIFO task that never sleeps is
            throttled by the kernel for 50 ms of every second (sched_rt_runtime_us):
            sleeping until 300 µs before each deadline keeps it under that budget.
        lock_memory: lock the process's memory (``runtime.realtime.lock_memory``).
        cpu_latency_qos: hold a 0 µs CPU wake-up latency request while the loop runs
            (``runtime.realtime.CpuLatencyRequest``).
        pacing: ``"shared"`` (sleep, then spin ``spin_s``) or ``"dedicated"``: SCHED_FIFO,
            pinned to ``dedicated_cpu``, spinning the whole wait, with the real-time
            throttle lifted or on an isolated CPU (``runtime.dedicated_core``; the
            process refuses to start when the machine allows neither). Live only.
        dedicated_cpu: the CPU of the dedicated mode; ``None``: the first isolated
            CPU, else the last one.
        overrun: ``"report"`` (the simulation's default): repeated late ticks are
            counted in the loop's health and latch nothing (a late tick in simulation
            endangers nobody; the console shows a warning with the count);
            ``"latch"``: they latch ``overrun`` on both arms, as the robot's library
            aborts a loop that misses its packets (real arms always latch).
        link: the simulated link between the sides (``control.link.delay``; ``None``: none),
            changed live by ``SetLink``.
        passivity: both sides' energy accounting (``control.link.passivity``), likewise.
        autoconfirm: the simulated arms' loops give themselves the word for each start-up
            motion (the default); off, each waits for the console's confirm button, as a
            real arm's does (``haptwin up --confirm-motions``).
    """

    sim: SimConfig = field(default_factory=SimConfig)
    coupling: CouplingConfig = field(default_factory=CouplingConfig)
    participant_seed: int = 0
    autopilot: bool = False
    live: bool = True
    realtime_priority: bool = True
    server_timeout_s: float | None = 3.0
    exit_after_s: float = 2.0
    startup_grace_s: float = STARTUP_GRACE_S
    max_ticks: int | None = None
    spin_s: float | None = 0.0003
    lock_memory: bool = True
    cpu_latency_qos: bool = False
    pacing: str = SHARED
    dedicated_cpu: int | None = None
    overrun: str = REPORT
    link: LinkConfig | None = None
    passivity: str = "off"
    autoconfirm: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "passivity", PassivityMode.parse(self.passivity).value)
        if self.server_timeout_s is not None and not self.server_timeout_s > 0:
            raise ConfigError("server_timeout_s", "must be positive or None")
        if not 0 <= self.startup_grace_s <= 120:
            raise ConfigError("startup_grace_s", "must be in [0, 120] s")
        if self.pacing not in PACING_MODES:
            raise ConfigError("pacing", f"{self.pacing!r} is not one of {', '.join(PACING_MODES)}")
        if self.pacing == DEDICATED and not self.realtime_priority:
            raise ConfigError("pacing", "dedicated pacing runs at SCHED_FIFO: realtime_priority")
        if self.overrun not in OVERRUN_POLICIES:
            raise ConfigError(
                "overrun", f"{self.overrun!r} is not one of {', '.join(OVERRUN_POLICIES)}"
            )
        if self.dedicated_cpu is not None and self.dedicated_cpu < 0:
            raise ConfigError("dedicated_cpu", "must be a CPU number (0 or more) or None")
        if self.link is not None:
            check_torque_delay(self.coupling.condition, self.link.delay_s, self.passivity)

    @property
    def dedicated(self) -> bool:
        """True when the live loop takes a CPU of its own."""
        return self.live and self.pacing == DEDICATED


@dataclass(frozen=True)
class Resume:
    """Where a control process started after a lost one takes over.

    Attributes:
        faults: fault names to latch on both sides at the first tick (the arms start in
            the damped stop; only a reset clears it). Never empty.
        trial_id: the last trial id used, so that new trials do not reuse ids.
        tick: the last tick published to the ring, so that ticks keep increasing.
    """

    faults: tuple[str, ...] = (Fault.ESTOP.value,)
    trial_id: int = 0
    tick: int = -1

    def __post_init__(self) -> None:
        if not self.faults:
            raise ConfigError("faults", "a resumed process starts with at least one fault")


def _send(replies: Connection, reply: cmd.Reply) -> bool:
    """Send a reply; False when the console's end is gone (it cannot be told anything)."""
    try:
        replies.send(reply)
    except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
        return False
    return True


def control_main(
    config: ProcessConfig,
    ring_name: str,
    commands: Connection,
    replies: Connection,
    resume: Resume | None = None,
) -> None:
    """Entry point of the control process (run with the 'spawn' start method)."""
    signals = StopSignals().install()  # before anything slow: Ctrl-C must not interrupt
    single_threaded_blas()  # no tick waits for a BLAS pool's threads
    from haptwin.sim.session import SimSession  # heavy imports after the fork point

    ring = TelemetryRing.attach(ring_name)
    ring.pid = os.getpid()
    session = SimSession(
        config.sim,
        config.coupling,
        config.participant_seed,
        autopilot=config.autopilot,
        link=config.link,
        passivity=config.passivity,
        autoconfirm=config.autoconfirm,
    )
    if resume is not None:
        for side in (session.pair.master, session.pair.slave):
            for fault in resume.faults:
                side.safety.latch(Fault(fault))
        session.trial_id = resume.trial_id
        session.tick_count = resume.tick + 1
    core = DedicatedCore(config.dedicated_cpu) if config.dedicated else None
    # Refused (DedicatedCoreRefused): the process ends here, before its first tick.
    grant = core.acquire() if core is not None else None
    realtime = fifo_priority(50) if config.realtime_priority else False
    locked = lock_memory() if config.lock_memory and config.live else False
    latency = CpuLatencyRequest(0) if config.cpu_latency_qos and config.live else None
    spin = None if core is not None else config.spin_s
    pacer = Pacer(session.world.timestep, live=config.live, spin=spin)
    latch_overrun = config.overrun == LATCH
    row_health = (
        INDEX["compute_us"],
        INDEX["lateness_us"],
        INDEX["late_ticks"],
        INDEX["missed_ticks"],
    )
    stop_at: int | None = None
    lost_at: float | None = None
    ramp: StopRamp | None = None  # once the process ends: until the arms are at rest
    dq_m, dq_s = (slice(INDEX[name], INDEX[name] + 7) for name in ("dq_m", "dq_s"))
    watch: ConsoleWatch | None = None  # from the first tick's check on
    # The last e-stop a loop acted on: a press during start-up (or while a lost process
    # was being replaced) is acted on at the first tick.
    estops = ring.estops_seen
    console_gone = False

    def ramp_down() -> int:
        """Latch the e-stop, the hand holding still, and end ``STOP_TICKS`` ticks from
        now at the earliest (or as planned), once the arms are at rest
        (``control.arm.stop_ramp``)."""
        session.pair.estop()
        session.hold_still()
        ring.state = ProcessState.STOPPING
        return stop_at if stop_at is not None else session.tick_count + STOP_TICKS

    def replied(envelope: cmd.Envelope, run: Callable[[], dict]) -> cmd.Reply:
        try:
            data = run()
            if isinstance(envelope.command, cmd.Reset):
                pacer.forget_late()  # a reset clears a latched overrun: it must not relatch
            # The command acts from this tick on: telemetry rows from it show it.
            return cmd.Reply(envelope.id, True, data={**data, "tick": session.tick_count})
        except HaptwinError as exc:
            return refusal(envelope.id, exc)

    # The commands in order. A Reset or StartTrial runs in steps, one in each tick's slack
    # after its row (SimSession.rebuild_steps), while the commands behind it wait; an
    # E-STOP or a stop of the process acts at once and cancels it (it has changed nothing
    # before its last step).
    waiting: deque[cmd.Envelope] = deque()
    rebuild: list = []  # [envelope, steps] of the Reset or StartTrial under way

    def cancel_rebuild(why: str) -> None:
        if rebuild:
            envelope, steps = rebuild
            steps.close()
            rebuild.clear()
            _send(replies, cmd.Reply(envelope.id, False, error=why))

    def step_rebuild() -> None:
        envelope, steps = rebuild

        def last_step() -> dict:
            try:
                next(steps)
            except StopIteration as end:
                return end.value
            raise _NotYet

        try:
            reply = replied(envelope, last_step)
        except _NotYet:
            return
        rebuild.clear()
        _send(replies, reply)

    ring.state = ProcessState.RUNNING
    _send(
        replies,
        cmd.Reply(
            0,
            True,
            data={
                "pid": os.getpid(),
                "realtime_priority": realtime,
                "memory_locked": locked,
                "cpu_latency_qos": latency is not None and latency.active,
                "pacing": DEDICATED if grant is not None else SHARED,
                "dedicated_core": grant,
            },
        ),
    )
    gc.collect()
    gc.disable()  # no collector pauses inside the loop; per-tick objects form no cycles
    clock = time.perf_counter
    try:
        while True:
            lateness = pacer.wait()
            start = clock()
            while not console_gone and commands.poll():
                try:
                    envelope = commands.recv()
                except (EOFError, OSError):  # the console's end closed: it is gone
                    console_gone = True
                    for side in (session.pair.master, session.pair.slave):
                        side.safety.latch(Fault.SERVER_LOST)
                    stop_at = ramp_down()
                    break
                if isinstance(envelope.command, cmd.Shutdown):
                    _send(replies, cmd.Reply(envelope.id, True))
                    stop_at = ramp_down()
                    continue
                if stop_at is None and isinstance(envelope.command, cmd.EStop):
                    cancel_rebuild("interrupted by the E-STOP")
                    _send(replies, replied(envelope, lambda e=envelope: session.apply(e.command)))
                    continue
                waiting.append(envelope)
            while waiting and not rebuild and stop_at is None:
                envelope = waiting.popleft()
                if isinstance(envelope.command, REBUILDS):
                    rebuild[:] = [envelope, session.rebuild_steps(envelope.command)]
                else:
                    _send(replies, replied(envelope, lambda e=envelope: session.apply(e.command)))
            if ring.estops != estops:  # the console's e-stop word: no pipe, no lock
                estops = ring.estops
                if stop_at is None:  # else the ending's ramp holds the e-stop already
                    cancel_rebuild("interrupted by the E-STOP")
                    session.apply(cmd.EStop())
                ring.ack_estop(estops, session.tick_count)
            if signals.requested and stop_at is None:
                stop_at = ramp_down()
            if stop_at is not None:  # nothing may lift the stop of a process that ends
                cancel_rebuild("the control process is stopping")
                while waiting:
                    envelope = waiting.popleft()
                    _send(
                        replies,
                        cmd.Reply(envelope.id, False, error="the control process is stopping"),
                    )
            if pacer.overrun and latch_overrun:
                for side in (session.pair.master, session.pair.slave):
                    side.safety.latch(Fault.OVERRUN)
            row = session.tick()
            row[row_health[1]] = lateness * 1e6
            row[row_health[2]] = pacer.late_ticks
            row[row_health[3]] = pacer.missed_ticks
            ring.count_lateness(lateness * 1e6)
            if session.tick_count % 100 == 0 and config.server_timeout_s is not None:
                now = time.monotonic()
                if watch is None:
                    watch = ConsoleWatch(config.server_timeout_s, config.startup_grace_s, now)
                if lost_at is None and watch.lost(ring.heartbeat_age(), now):
                    lost_at = now
                    for side in (session.pair.master, session.pair.slave):
                        side.safety.latch(Fault.SERVER_LOST)
                if watch.late:
                    ring.report_late_beats(watch.late, watch.worst_age_s)
                if lost_at is not None and now - lost_at > config.exit_after_s and stop_at is None:
                    stop_at = ramp_down()  # the process ends, through the ramp
            row[row_health[0]] = (clock() - start) * 1e6
            ring.write(row)
            if rebuild:  # after this tick's row: the tick keeps its deadline
                step_rebuild()
            if stop_at is not None:
                ramp = ramp or StopRamp(stop_at - STOP_TICKS)
                if ramp.done(session.tick_count, row[dq_m], row[dq_s]):
                    ring.report_ramp(ramp.outcome, ramp.ticks, ramp.speed)
                    break
            if config.max_ticks is not None and session.tick_count >= config.max_ticks:
                break
    finally:
        if core is not None:
            core.release()
        if latency is not None:
            latency.close()
        gc.enable()
        ring.state = ProcessState.EXITED
        ring.close()
