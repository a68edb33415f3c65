"""The process of one real arm: connect, check, configure, start-up sequence, coupling.

pylibfranka holds the GIL while it waits for the robot, so each arm has a process of its
own, paced by its robot's 1 kHz clock (``Driver.read`` blocks until the next state).
The two processes exchange their records through the lab link (``control.ipc.lab_link``);
each writes a telemetry ring the console reads as in simulation. The master's process
also takes the console's commands (condition, weights, fixture, obstacles, trials) from a
pipe, and runs the trial state machine on the slave's measured joint angles.

The master's record also carries the task's obstacles as its console last edited them,
so that the slave's start-up motions keep clear of them where they stand now
(``ArmLoop.set_layout``).

Start-up, in order: connect (a clear message if the robot's and the library's versions
differ), check mode and errors, set the collision thresholds and the payload, compare
the robot's gravity with ours, calibrate the torque filter from the arm at rest, pin
the process to its CPU, raise it to ``SCHED_FIFO`` and lock its memory (refused, named,
where real time is enforced: ``runtime.arm_realtime``), start torque control; then the
``ArmLoop`` phases (neutral pose, wait, align, coupling), each motion waiting for the console's word
(``ConfirmMotion``, the lab link's confirmation count). The process reports the outcome
to the console on ``status`` before its first tick, and later the cause of each fault when it
latches. Nothing here writes to disk or logs per tick.

Every way out ramps the arm into the damped stop (e-stop latched, ``STOP_TICKS`` ticks)
before the driver stops: the console's shutdown word, SIGINT or SIGTERM
(``runtime.stop_signals``; Ctrl-C reaches the arm processes too), and the master's
command pipe breaking because the console is gone (``server_lost``). A console whose
heartbeat stops latches ``server_lost`` and the process exits ``exit_after_s`` later.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection

import numpy as np

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.arm_record import fill_record, read_task, write_layout
from haptwin.control.arm.arm_state import ArmMode, ArmState
from haptwin.control.arm.console_watch import ConsoleWatch
from haptwin.control.arm.path_check import master_keepout
from haptwin.control.arm.safety import JOINT_MARGIN, Fault
from haptwin.control.arm.startup import measure_at_rest, unregistered_neutral
from haptwin.control.arm.stop_ramp import STOP_TICKS, StopRamp
from haptwin.control.config import CouplingConfig
from haptwin.control.drivers.base import ArmDriver
from haptwin.control.drivers.errors import DriverError
from haptwin.control.drivers.factory import make_driver
from haptwin.control.drivers.grasp import open_hand
from haptwin.control.drivers.libfranka_state import CLOCK_STOPPED
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, LabLink, Phase
from haptwin.control.ipc.layout import FAULT_BITS, INDEX, WIDTH, TrialState, unbits
from haptwin.control.ipc.net_peer import NetPeer
from haptwin.control.ipc.refusal import refusal
from haptwin.control.ipc.ring import ProcessState, TelemetryRing
from haptwin.control.lab_config import LabConfig
from haptwin.control.limits import JointLimits
from haptwin.control.link.delay import DelayedReceiver, LinkConfig, link_watchdog
from haptwin.control.model import ArmModel
from haptwin.errors import HaptwinError
from haptwin.runtime.arm_realtime import prepare_realtime
from haptwin.runtime.lab_commands import LabCommands
from haptwin.runtime.lab_telemetry import fill_row
from haptwin.runtime.link_setting import LinkSetting, emulated
from haptwin.runtime.process import ProcessConfig, Resume
from haptwin.runtime.realtime import single_threaded_blas
from haptwin.runtime.stop_signals import StopSignals

#: The record's link_delay, link_jitter and link_loss (``write_emulated_stats``).
_LINK_STATS = slice(RECORD["link_delay"], RECORD["link_loss"] + 1)
#: Exit code of an arm process whose start-up checks failed.
EXIT_STARTUP_FAILED = 3


@dataclass
class LoopView:
    """What a driver's wrapper (``ArmProcessConfig.wrap``) may see of its arm's loop: the
    trial's state (the master's console runs the trials) and whether the arm is coupled
    with nothing latched. The arm process fills it in once its loop exists."""

    trial: Callable[[], TrialState] = lambda: TrialState.IDLE
    coupled: Callable[[], bool] = lambda: False
    #: The loop is in its coupled phase, latched or not (a person's hands stay on the
    #: master through a stop).
    holding: Callable[[], bool] = lambda: False
    #: The other arm's latest record (``lab_link.RECORD``), ``None`` before its first.
    peer: Callable[[], np.ndarray | None] = lambda: None


#: Wraps an arm's driver: ``wrap(role, driver, view)`` gives the driver the loop drives.
DriverWrap = Callable[[str, ArmDriver, LoopView], ArmDriver]


#: The stale-packet watchdog [s] a simulated arm waits at least for the other arm's
#: record. A simulated arm's clock is its world's, which steps only while its process
#: runs; two arm processes and a console share the machine, and a process the machine
#: passes over for tens of milliseconds would latch the 20 ms a real arm keeps (measured:
#: ``stale_packet`` within seconds on a 2-core machine under a profiler's load). Nothing
#: real moves and nobody holds a simulated master; a real arm keeps its own watchdog
#: whatever its peer is. A dead peer process still stops the arm within half a second.
SIMULATED_WATCHDOG_S = 0.5


@dataclass(frozen=True)
class ArmProcessConfig:
    """What one arm process needs: its role, the lab and the coupling (``process``)."""

    role: str
    lab: LabConfig
    process: ProcessConfig
    #: the network link's key (``runtime.link_key``), with ``lab.link`` only
    link_key: bytes = b""
    #: put around the arm's driver once its start-up checks are done (a test's scripted
    #: hand or lost commands, ``tests.helpers.arm_wraps``), or ``None``. Only Python can
    #: set it (``LabSupervisor``'s ``wrap``): no lab file, flag or request names one.
    wrap: DriverWrap | None = None
    #: where a process started after a lost one takes over (simulated arms only,
    #: ``LabSupervisor.restart``): its faults latched from the first tick, its ticks and
    #: trial ids going on; ``None``: a fresh start
    resume: Resume | None = None

    def coupling(self) -> CouplingConfig:
        """The coupling, its watchdog counted from the network link's longest delay, or
        from the emulated link's (``emulated_link``); a simulated arm's waits at least
        ``SIMULATED_WATCHDOG_S``."""
        coupling = self.process.coupling
        watchdog_s = self.watchdog_s(self.emulated_link)
        if watchdog_s == coupling.safety.watchdog_s:
            return coupling
        safety = dataclasses.replace(coupling.safety, watchdog_s=watchdog_s)
        return dataclasses.replace(coupling, safety=safety)

    def watchdog_s(self, emulated: LinkConfig | None) -> float:
        """The stale-packet watchdog [s] over the network link or the ``emulated`` one
        (``None``: none), at least ``SIMULATED_WATCHDOG_S`` for a simulated arm."""
        watchdog_s = self.process.coupling.safety.watchdog_s
        if self.lab.link is not None:
            watchdog_s = self.lab.link.watchdog_s(watchdog_s)
        elif emulated is not None:
            watchdog_s = link_watchdog(watchdog_s, emulated)
        if self.lab.arm(self.role).simulated:
            watchdog_s = max(watchdog_s, SIMULATED_WATCHDOG_S)
        return watchdog_s

    @property
    def emulated_link(self) -> LinkConfig | None:
        """The delay, jitter and loss emulated at each arm's receiving end of the shared
        memory (``process.link``: ``haptwin up --delay-ms``), ``None`` when there are none."""
        return emulated(self.process.link)


def lab_models(config: ArmProcessConfig) -> dict[str, ArmModel]:
    """Our models of both arms: end effector at the peg tip, the lab's payload on the slave."""
    from haptwin.sim.world import arm_models

    scene = config.process.sim.scene
    if config.lab.payload is None:
        return arm_models(scene)
    common = dict(
        tool_offset=scene.layout.peg.tip_offset,
        finger_opening=scene.fingers,
        armature=scene.armature,
    )
    return {
        "master": ArmModel(payload=None, **common),
        "slave": ArmModel(payload=config.lab.payload, **common),
    }


def neutral_pose(config: ArmProcessConfig, slave_model: ArmModel) -> np.ndarray:
    """The lab's neutral pose [rad], (7,), the same for both arms: configured, or the
    task layout's; while the layout's start hole is not registered on the table
    (``LabConfig.registered``), the approach pose above it instead when that pose has
    the peg in it (``startup.unregistered_neutral``)."""
    layout = config.process.sim.scene.layout
    if config.lab.startup.neutral_q is not None:
        neutral = np.asarray(config.lab.startup.neutral_q, dtype=float)
    else:
        from haptwin.control.arm.neutral import neutral_q

        neutral = neutral_q(layout, slave_model)
    if config.lab.registered:
        return neutral
    limits = JointLimits.of(config.lab.slave.robot)
    return unregistered_neutral(
        slave_model, neutral, layout, config.lab.startup, limits, JOINT_MARGIN
    )


#: Sleep until this long [s] before each deadline of a simulated arm, then spin
#: (``runtime.pacing``): two arm processes and a console share a 2-core machine.
SIMULATED_SPIN_S = 0.0003


def lab_driver(role: str, lab: LabConfig, model: ArmModel, sim) -> ArmDriver:
    """The driver of ``lab``'s arm ``role``: a robot's (``drivers.factory.make_driver``)
    or, for ``robot = "sim"``, a simulated arm in a world of ``sim`` (a ``SimConfig``),
    paced on the wall clock at its 1 kHz (``sim.lab_arm``)."""
    if lab.arm(role).simulated:
        from haptwin.runtime.pacing import Pacer
        from haptwin.sim.lab_arm import SimulatedLabArm

        pace = Pacer(sim.scene.timestep, live=True, spin=SIMULATED_SPIN_S).wait
        return SimulatedLabArm(role, model, sim, pace)
    return make_driver(role, lab.arm(role), model, lab.allow_no_rt)


def check_ready(name: str, state: ArmState) -> None:
    """Refuse to start an arm that reports errors or cannot take commands."""
    if state.errors:
        raise DriverError(
            f"{name}: the robot reports errors {list(state.errors)}; clear them (Desk, or "
            "the console's reset after start) and start again"
        )
    if state.mode in (ArmMode.USER_STOPPED, ArmMode.GUIDING, ArmMode.OTHER, ArmMode.REFLEX):
        raise DriverError(
            f"{name}: the robot is in mode {state.mode.value}; release the user stop and the "
            "guiding button, open the brakes and activate the FCI in Desk"
        )


def _connect(config: ArmProcessConfig, view: LoopView):
    role = config.role
    arm = config.lab.arm(role)
    models = lab_models(config)
    for name, model in models.items():  # each robot type's own joint limits
        JointLimits.of(config.lab.arm(name).robot).apply_to(model)
    neutral = neutral_pose(config, models["slave"])
    JointLimits.of(config.lab.arm(role).robot).check_pose(neutral, JOINT_MARGIN, "neutral pose")
    driver = lab_driver(role, config.lab, models[role], config.process.sim)
    check_ready(role, driver.first_state())
    payload = models["slave"].payload if role == "slave" else None
    diff = driver.configure(config.lab.collision, payload, config.lab.arm(role).gravity)
    noise, offset = measure_at_rest(driver)  # the sensor at rest, before control starts
    driver.tau_offset = offset  # removed from every later tau_J
    if config.wrap is not None:
        driver = config.wrap(role, driver, view)
    gripper = open_hand(role, arm.robot, arm.address) if arm.hand else None
    if gripper is not None:
        gripper.check_now()  # a Franka Hand holding no peg refuses the start
    realtime = prepare_realtime(
        role,
        config.lab.arm(role).cpu,
        config.lab.allow_no_rt or arm.simulated,  # a simulated arm needs no real time
        want_fifo=config.process.realtime_priority,
    )
    if arm.simulated and role == "master":  # the simulated person holds it
        driver.attach_hands(
            config.process.participant_seed,
            config.process.autopilot,
            peer=lambda: view.peer(),
            holding=lambda: view.holding(),
        )
    driver.start()
    info = {**driver.info(), **realtime, "gravity_diff_nm": round(diff, 3)}
    info["realtime_enforced"] = None if arm.simulated else not config.lab.allow_no_rt
    info["layout_registered"] = config.lab.registered
    info["noise_std_nm"] = [round(float(v) ** 0.5, 4) for v in noise.measurement]
    info["tau_offset_nm"] = [round(float(v), 4) for v in offset]
    if gripper is not None:
        info["grasp_width_mm"] = round(gripper.latest.width * 1000, 2)
    return driver, neutral, info, models, noise, gripper


def open_net_peer(config: ArmProcessConfig) -> NetPeer | None:
    """This arm's end of the network link (the master listens, the slave connects), or
    ``None`` when the arms share memory."""
    link = config.lab.link
    if link is None:
        return None
    if config.role == "master":
        return NetPeer(config.role, config.link_key, listen=(link.listen_endpoint,))
    return NetPeer(config.role, config.link_key, connect=(link.endpoint,))


def write_link_stats(record: np.ndarray, net: NetPeer) -> np.ndarray:
    """The link as this arm's end measured it, in its record (and so in both arms'
    telemetry, ``lab_telemetry.fill_row``)."""
    record[RECORD["link_delay"]] = net.stats.delay_s
    record[RECORD["link_jitter"]] = net.stats.jitter_s
    record[RECORD["link_loss"]] = net.stats.loss
    record[RECORD["link_refused"]] = net.refusals
    return record


def write_emulated_stats(record: np.ndarray, receiver: DelayedReceiver) -> np.ndarray:
    """The emulated link as this arm's receiving end measured it, in its record."""
    stats = receiver.stats
    record[RECORD["link_delay"]] = stats.delay_s
    record[RECORD["link_jitter"]] = stats.jitter_s
    record[RECORD["link_loss"]] = stats.loss
    return record


def _tell(pipe: Connection, message: object) -> None:
    """Send to the console, which may be gone: the loop carries on without it."""
    try:
        pipe.send(message)
    except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
        pass


def _words(exc: BaseException) -> str:
    """The library's own text of ``exc`` (its type's name when it has none)."""
    return str(exc) or type(exc).__name__


def _read(driver, last: ArmState | None, loop: ArmLoop) -> ArmState:
    """The driver's next state. The drivers catch their library's exceptions themselves
    (``drivers.fr3``, ``drivers.panda``); should one still escape, the last state stands
    in with its clock stopped and the fault latches with the library's words, so that the
    process ramps its arm down and stays up for a reset. With no state yet it re-raises."""
    try:
        return driver.read()
    except Exception as exc:
        if last is None:
            raise
        loop.latch(Fault.ARM_FAULT, f"{loop.role}: the library failed a read: {_words(exc)}")
        return dataclasses.replace(last, errors=(*last.errors, CLOCK_STOPPED))


def _ramp_down(loop: ArmLoop, ring: TelemetryRing, tick: int) -> int:
    """Latch the e-stop (damped stop, rate limited); the tick at which to exit."""
    loop.estop()
    ring.state = ProcessState.STOPPING
    return tick + STOP_TICKS


def _resume(
    resume: Resume,
    lost: np.ndarray | None,
    loop: ArmLoop,
    lab_commands: LabCommands | None,
    placements: list[int],
) -> int:
    """Take over from a lost process (``ArmProcessConfig.resume``): latch its faults, go
    on with its trial ids and the placements its last record counted (``lost``), so
    that the other arm sees no new one; the first tick's number."""
    for name in resume.faults:
        with contextlib.suppress(ValueError):  # a robot error is not a fault to latch
            loop.latch(Fault(name), f"{loop.role}: started again after its process was lost")
    if lab_commands is not None:
        lab_commands.trial.id = resume.trial_id
    if lost is not None and placements[0] >= 0:
        placements[0] = int(lost[RECORD["placements"]])
    return resume.tick + 1


def arm_main(
    config: ArmProcessConfig,
    link_name: str,
    ring_name: str,
    status: Connection,
    commands: Connection | None = None,
    replies: Connection | None = None,
) -> None:
    """Entry point of one arm's process (run with the 'spawn' start method)."""
    signals = StopSignals().install()  # before connecting: Ctrl-C must not interrupt
    single_threaded_blas()  # no tick waits for a BLAS pool's threads
    role = config.role
    peer_role = "slave" if role == "master" else "master"
    link = LabLink.attach(link_name)
    ring = TelemetryRing.attach(ring_name)
    ring.pid = os.getpid()
    link.set_pid(role, os.getpid())
    # a process started after a lost one: the lost one's last record, before this one's
    lost = link.read(role) if config.resume is not None else None
    record = np.zeros(RECORD_WIDTH)
    record[RECORD["phase"]] = Phase.CONNECTING
    link.publish(role, record)
    pc = config.process
    layout = pc.sim.scene.layout
    net: NetPeer | None = None
    view = LoopView()
    try:
        net = open_net_peer(config)
        driver, neutral, info, models, noise, gripper = _connect(config, view)
        loop = ArmLoop(  # a descent the IK cannot follow is refused here
            role,
            driver,
            config.coupling(),
            config.lab.startup,
            neutral,
            obstacles=layout.obstacle_centres() if role == "master" else (),
            layout=layout if role == "slave" else None,
            noise=noise,
            passivity=config.process.passivity,
            keepout=(
                master_keepout(config.lab.master, layout.table_height, config.lab.startup.clearance)
                if role == "master"
                else None
            ),
            registered=config.lab.registered,
            # the simulation's convenience, never a real arm's: ``LabConfig.simulated``
            autoconfirm=pc.autoconfirm and config.lab.simulated,
        )
    except Exception as exc:  # haptwin's refusals and the robot library's own errors
        if not isinstance(exc, HaptwinError):
            exc = DriverError(f"{role}: the robot's library refused the start-up: {_words(exc)}")
        record[RECORD["phase"]] = Phase.FAILED
        link.publish(role, record)
        if net is not None:
            net.publish(record)
        status.send({"ok": False, "role": role, "error": str(exc)})
        ring.state = ProcessState.EXITED
        ring.close()
        link.close()
        if net is not None:
            net.close()
        os._exit(EXIT_STARTUP_FAILED)
    peer_buf = np.zeros(RECORD_WIDTH)
    # A trial's start on simulated arms places both at the neutral pose: the master at
    # once, the slave when the master's record shows the new count (``placements``).
    placements = [0]
    realign = [False]

    def place_both() -> int:
        driver.place_at_neutral()
        placements[0] += 1
        realign[0] = True
        return placements[0]

    lab_commands = (
        LabCommands(
            loop.side,
            layout,
            lambda: unbits(peer_buf[RECORD["faults"]], FAULT_BITS),
            slave_model=models["slave"],
            coupled=lambda: loop.phase is Phase.COUPLED,
            link_delay_s=(
                config.lab.link.max_delay_ms / 1e3
                if config.lab.link is not None
                else (pc.link.delay_s if pc.link is not None else 0.0)
            ),
            person=driver if getattr(driver, "hands", None) is not None else None,
            place=place_both if config.lab.simulated else None,
            relink=(lambda command: link_setting.set(command, state)) if net is None else None,
            outage=lambda seconds: link_setting.drill(seconds),
        )
        if role == "master"
        else None
    )
    slave_q, slave_faults, slave_errors = RECORD["q"], RECORD["faults"], RECORD["errors"]
    if lab_commands is not None:
        view.trial = lambda: lab_commands.trial.state
    view.coupled = lambda: loop.phase is Phase.COUPLED and not loop.safety.faults
    view.holding = lambda: loop.phase is Phase.COUPLED
    seen: list[np.ndarray | None] = [None]  # the other arm's record as last delivered
    view.peer = lambda: seen[0]
    link_setting = LinkSetting(role, pc.link, pc.passivity, config.watchdog_s, loop)
    # a simulated arm's world shows what only it knows: the slave's task, the true torques
    observe = getattr(driver, "observe_world", None)
    follow_placements = role == "slave" and config.lab.simulated
    if follow_placements:
        placements[0] = -1  # until the master's first record
    # a simulated slave's world places the obstacles its loop takes from the master's record
    place = getattr(driver, "set_layout", None) if role == "slave" else None
    placed = loop.layout
    record[RECORD["task"]] = np.nan
    estops, resets, confirms = link.estops, link.resets, link.confirms
    # Two hosts: this host's console sees the other arm through the record mirrored into
    # its lab link, and the slave takes its resets from the master's console, through
    # the master's record (the master acts on its console's reset first, and a slave
    # that followed its own console's count would be out of step with it).
    remote = config.lab.link is not None and config.lab.link.here != "both"
    follow_resets = remote and role == "slave"
    mirrored, followed_session = -1, None
    mismatch_told = False
    loop.resets_seen = resets
    row = np.zeros(WIDTH)
    tick = 0
    if config.resume is not None:
        tick = _resume(config.resume, lost, loop, lab_commands, placements)
    ring.state = ProcessState.RUNNING  # pinned, SCHED_FIFO, locked: arm_realtime
    _tell(status, {"ok": True, "role": role, "pid": os.getpid(), **info})
    stop_at, lost_at = None, None
    ramp: StopRamp | None = None  # once the process ends: until the arm is at rest
    watch: ConsoleWatch | None = None  # from the first tick's check on
    state: ArmState | None = None
    window_start, window_ticks, rate = time.monotonic(), 0, 0.0
    last_now: float | None = None
    reason = ""
    console_gone = False
    clock = time.perf_counter
    if gripper is not None:
        gripper.start()  # read at the hand's own rate; the tick takes its latest reading
    gc.collect()
    gc.disable()  # no collector pauses inside the loop
    try:
        while True:
            state = _read(driver, state, loop)  # blocks until the robot's next state
            start = clock()
            now = time.monotonic()
            if gripper is not None and Fault.GRASP_LOST not in loop.safety.faults:
                lost = gripper.lost(now)
                if lost:  # the peg dropped: a latched stop, and the live trial aborts
                    loop.latch(Fault.GRASP_LOST, f"{role}: {lost}")
            if commands is not None and lab_commands is not None:
                while not console_gone and commands.poll():
                    try:
                        envelope = commands.recv()
                    except (EOFError, OSError):  # the console's end closed: it is gone
                        console_gone = True
                        loop.safety.latch(Fault.SERVER_LOST)
                        if stop_at is None:
                            stop_at = _ramp_down(loop, ring, tick)
                        break
                    if stop_at is not None:
                        reply = cmd.Reply(envelope.id, False, error="the arm process is stopping")
                    else:
                        try:
                            data = lab_commands.apply(envelope.command)
                            reply = cmd.Reply(envelope.id, True, data={**data, "tick": tick})
                        except HaptwinError as exc:
                            reply = refusal(envelope.id, exc)
                    if replies is not None:
                        _tell(replies, reply)
            if realign[0]:  # placed at the neutral pose by a command of this tick
                realign[0] = False
                state = driver.current_state()
                loop.realign(state)
            if link.confirms != confirms:  # the console's word for a start-up motion
                confirms = link.confirms
                loop.confirm(link.confirmed)
            if link.estops != estops:
                estops = link.estops
                loop.estop()
                if lab_commands is not None:
                    lab_commands.estopped()
            if link.resets != resets and stop_at is None and not follow_resets:
                # no reset lifts an ending's stop
                resets = link.resets
                if lab_commands is not None:
                    lab_commands.reset()
                try:
                    loop.reset(state, now, resets)
                except DriverError as exc:
                    loop.reason = str(exc)
            if (link.shutdown or signals.requested) and stop_at is None:
                stop_at = _ramp_down(loop, ring, tick)
            if tick % 100 == 0 and pc.server_timeout_s is not None:
                if watch is None:
                    watch = ConsoleWatch(pc.server_timeout_s, pc.startup_grace_s, now)
                if lost_at is None and watch.lost(link.heartbeat_age(), now):
                    lost_at = now
                    loop.safety.latch(Fault.SERVER_LOST)
                if watch.late:
                    ring.report_late_beats(watch.late, watch.worst_age_s)
                if lost_at is not None and now - lost_at > pc.exit_after_s and stop_at is None:
                    stop_at = _ramp_down(loop, ring, tick)  # the process ends, through the ramp
            if net is None:
                peer = link.read(peer_role, out=peer_buf)
            else:
                peer = net.read(peer_buf)
                if net.mismatch and not mismatch_told:  # another haptwin on the other host
                    mismatch_told = True
                    _tell(status, {"reason": f"{role}: {net.mismatch}"})
                if remote and peer is not None and net.latest_seq != mirrored:
                    mirrored = net.latest_seq
                    link.publish(peer_role, peer)
                if follow_resets and peer is not None:
                    theirs = int(peer[RECORD["resets_seen"]])
                    if net.sessions != followed_session:  # a master process (re)started
                        followed_session, resets = net.sessions, theirs
                        loop.resets_seen = theirs  # in step with it; no stop is cleared
                    elif theirs > resets and stop_at is None:  # the master's console's reset
                        resets = theirs
                        try:
                            loop.reset(state, now, resets)
                        except DriverError as exc:
                            loop.reason = str(exc)
            peer = link_setting.deliver(peer)  # emulated delay, jitter, loss; the drill
            if role == "slave" and peer is not None and net is None:
                link_setting.follow(peer, state)  # the master's console set a new link
            if follow_placements and peer is not None:
                count = int(peer[RECORD["placements"]])
                if placements[0] < 0:  # the first record: in step with the master
                    placements[0] = count
                elif count != placements[0]:  # the master placed itself: the slave follows
                    placements[0] = count
                    driver.place_at_neutral()
                    state = driver.current_state()
                    loop.realign(state)
            if peer is not None:
                seen[0] = peer
            tau = loop.step(state, peer, now)
            if place is not None and loop.layout is not placed:
                placed = loop.layout
                place(placed)
            try:
                driver.write(tau)
            except Exception as exc:  # the drivers keep libfranka's errors; a last net
                loop.latch(Fault.ARM_FAULT, f"{role}: the library failed a command: {_words(exc)}")
            if lab_commands is not None:
                lab_commands.step_trial(
                    state.time,
                    loop.safety.faults + state.errors,
                    None if peer is None else peer[slave_q],
                    0.0 if peer is None else peer[slave_faults],
                    0.0 if peer is None else peer[slave_errors],
                    None if peer is None else read_task(peer),
                    0 if peer is None else int(peer[RECORD["placements"]]),
                )
            if loop.reason != reason:  # rare: a fault's cause, once, for the console
                reason = loop.reason
                _tell(status, {"reason": reason})
            window_ticks += 1
            if now - window_start >= 1.0:
                rate = window_ticks / (now - window_start)
                window_start, window_ticks = now, 0
            fill_record(record, loop, state, tau, tick, rate)
            record[RECORD["placements"]] = placements[0]
            if observe is not None:
                observe(record)
            if lab_commands is not None:
                write_layout(record, lab_commands.layout, lab_commands.layout_version)
            if net is not None:
                write_link_stats(record, net)
            elif link_setting.receiver is not None:
                write_emulated_stats(record, link_setting.receiver)
            else:
                record[_LINK_STATS] = 0.0  # the records pass as they are
            record[RECORD["link_set"]] = link_setting.row
            record[RECORD["outage"]] = link_setting.outage
            link.publish(role, record)
            if net is not None:
                net.publish(record)
            version = lab_commands.layout_version if lab_commands is not None else 0
            trial = lab_commands.trial if lab_commands is not None else None
            fill_row(row, loop, record, peer, version, trial, lab_commands and lab_commands.person)
            late = 0.0 if last_now is None else max(now - last_now - 0.001, 0.0)
            last_now = now
            row[INDEX["lateness_us"]] = late * 1e6
            ring.count_lateness(late * 1e6)
            row[INDEX["compute_us"]] = (clock() - start) * 1e6
            ring.write(row)
            tick += 1
            if stop_at is not None:
                ramp = ramp or StopRamp(stop_at - STOP_TICKS)
                if ramp.done(tick, state.dq):
                    ring.report_ramp(ramp.outcome, ramp.ticks, ramp.speed)
                    break
    finally:
        gc.enable()
        if gripper is not None:
            gripper.stop()
        try:
            driver.stop()
        except Exception as exc:  # the robot has stopped by itself: nothing more to end
            _tell(status, {"reason": loop.reason or f"{role}: stop failed: {_words(exc)}"})
        ring.state = ProcessState.EXITED
        ring.close()
        link.close()
        if net is not None:
            net.close()
