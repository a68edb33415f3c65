"""One arm's tick: start-up phases, its side of the coupling, the watch, one safety stage.

Every arm, simulated or real, runs under an ``ArmLoop``. Each arm process
(``runtime.arm_process``) owns one; the simulation steps two in one process, one per
simulated arm, over the in-process lockstep carrier (``control.link.lockstep``). Per tick
it gets the arm's state and the other arm's latest record from the shared-memory link
(``control.ipc.lab_link``) and returns the torque to command. Every torque, in every
phase, leaves through the side's one ``SafetyStage``: finite, clamped to 87/12 N·m and
rate-limited from the command the robot last received, damped stop while a fault is
latched; the stage also stops a joint that nears its limit, with the limits of the robot
this arm is (an FR3's differ from a Panda's, ``limits.JOINT_POSITION_LIMITS``).

Phases (``Phase``): TO_NEUTRAL (minimum-jerk move, joint PD) → AT_NEUTRAL (hold, wait for
the other arm) → ALIGN (the slave's reference walks slowly to the master, the master
holds) → COUPLED (``MasterSide``/``SlaveSide`` as in simulation). A latched fault freezes
the phase; only ``reset()`` (an explicit operator command) clears it, and coupling then
engages again only after a new ALIGN.

No motion starts without the console's word (``confirm``, ``lab_link.Motion``): the arm
holds where it stands and shows the motion it waits for (``awaiting``) until the
operator, hands off the master and standing by the stop, confirms it. Given the task
``layout`` (the slave) and a neutral pose with the peg in the start hole, TO_NEUTRAL is
two motions: APPROACH, a joint move to the pose with the peg ``approach_height`` above
the start block, then DESCEND, the peg straight down into the hole
(``startup.VerticalDescent``, checked by IK at its points). The approach and, after
every reset, the align walk toward the master are checked against the table, the blocks
and the obstacles before the arm waits for their word (``path_check``, a sample per
tick); a path that would hit something latches ``startup`` with a reason naming it.
An arm already at the neutral pose skips the motions to it. The slave checks against
the obstacles where the console last put them: the master's record carries them
(``ipc.obstacle_record``), and an edit checks anew a motion still waiting for its word
(the word given for the old path no longer counts) and the rest of one under way
(``set_layout``).

The master is held by a person's hand in every phase: whatever torque its phase
computes (the moves', the holds' and the coupled one) passes its cap
(``MasterSide.cap``, ``master_cap``: 40 N at the handle, 20/5 N·m per joint) before the
safety stage, and ``cap_scale`` says how much it took. Its move to the neutral pose is
slow (``lab_config.MASTER_JOINT_SPEED_MAX``, ``MASTER_HANDLE_SPEED_MAX``), checked
against its table, its base and the keep-out box on the person's side (``keepout``),
and it pauses when the person pushes back (``startup.PushWatch``: τ_ext = τ_J − g beyond
``StartupConfig.push_torque``): the master then holds where the hand leaves it,
yielding while the push lasts, and waits for the console's word (``Motion.RESUME``);
the move then starts again from there, its path checked anew.

Every timeout runs on this arm's robot clock: each state adds the robot time since the
previous one (``driver.elapsed``, libfranka's ``readOnce`` duration; ``dt`` for a
driver without one), so a state the robot skipped still counts its milliseconds. The
other arm's record is as old as the robot time since its tick counter last moved. A
peer process that stops publishing trips the watchdog (``stale_packet``) after
``watchdog_s``; a stall of the clock both arms share (a simulator serving both, the
machine pausing every process) ages nothing, since it stops this arm's states too. The
sides see the record's own time plus that age as ``now``. The start-up's moves and
phase timeouts run on the same clock.

A reset of an arm whose robot reports errors runs libfranka's error recovery at the
next tick, after the record saying so (``recovering``) is out: the other arm does not
age a recovering arm's record (for at most ``RECOVERY_MAX_S``), so one reset recovers
both arms. Every latched fault has a reason (``reason``), the first one kept.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from haptwin.control.arm.align import AlignStatus, AlignWalk
from haptwin.control.arm.arm_state import ArmState
from haptwin.control.arm.arm_watch import ArmWatch
from haptwin.control.arm.master_side import MasterOutput, MasterSide
from haptwin.control.arm.path_check import (
    ARM_POINTS,
    CHECKS_PER_TICK,
    MASTER_POINTS,
    Keepout,
    PathCheck,
    align_walk,
    joint_line,
)
from haptwin.control.arm.safety import JOINT_MARGIN, Fault
from haptwin.control.arm.slave_side import SlaveOutput, SlaveSide
from haptwin.control.arm.startup import (
    JointMove,
    PushWatch,
    VerticalDescent,
    handle_speed_duration,
    hold_torque,
    start_hole_descent,
)
from haptwin.control.config import Condition, CouplingConfig, KalmanNoise
from haptwin.control.drivers.base import ArmDriver
from haptwin.control.drivers.errors import DriverError
from haptwin.control.ipc.lab_link import RECORD, Motion, Phase
from haptwin.control.ipc.layout import FAULT_BITS, bits
from haptwin.control.ipc.obstacle_record import read_obstacles
from haptwin.control.lab_config import (
    MASTER_HANDLE_SPEED_MAX,
    MASTER_JOINT_SPEED_MAX,
    StartupConfig,
)
from haptwin.control.laws.torque_filter import TorqueKalmanFilter
from haptwin.control.limits import JointLimits
from haptwin.control.link.packets import MasterPacket, SlavePacket
from haptwin.control.link.passivity import TORQUE_DELAY_LIMIT_S, PassivityMode, make_port
from haptwin.errors import HaptwinError
from haptwin.task.layout import TaskLayout

_F_TIME, _F_PHASE, _F_TICK = RECORD["time"], RECORD["phase"], RECORD["tick"]
_F_FAULTS, _F_RESETS = RECORD["faults"], RECORD["resets_seen"]
_F_RECOVERING, _F_AWAITING = RECORD["recovering"], RECORD["awaiting"]
_F_ENERGY, _F_LINK_DELAY = RECORD["energy_out"], RECORD["link_delay"]
_F_LEVEL = RECORD["energy_obs"]
_F_LAYOUT, _F_OBSTACLES = RECORD["layout_version"], RECORD["obstacles"]
_F_Q, _F_DQ, _F_TAU_EXT, _F_X = RECORD["q"], RECORD["dq"], RECORD["tau_ext"], RECORD["x"]
_F_LINK_SETS = RECORD["link_set"].start
_PHASES = {int(p): p for p in Phase}
#: Ticks in a row over which a link slower than ``TORQUE_DELAY_LIMIT_S`` latches
#: ``link_delay`` under joint torque coupling without passivity.
_SLOW_LINK_TICKS = 50

#: Longest robot time [s] the other arm's record may stand still while it recovers.
RECOVERY_MAX_S = 10.0
#: Longest robot time [s] one state may add to the align reference's step.
_MAX_STEP_S = 0.005
#: Reasons of faults latched without one of their own.
_REASONS = {
    Fault.ESTOP: "stopped by the console (e-stop or shutdown)",
    Fault.NON_FINITE: "a command was not finite (NaN or infinity); nothing of it was sent",
    Fault.OVERRUN: "the loop missed its deadlines",
    Fault.SERVER_LOST: "the console stopped answering",
}


class ArmLoop:
    """Per-tick logic of one arm, simulated or real.

    Args:
        role: ``"master"`` or ``"slave"``.
        driver: the arm (already in torque control when ``step`` is first called).
        coupling: the coupling (gains, safety, condition, fixtures).
        startup: the start-up sequence and watch settings.
        neutral_q: the neutral pose [rad], (7,).
        dt: the nominal tick [s] (the robot's clock paces the real one).
        obstacles: obstacle centres [m], (N, 3), slave base frame (master only).
        layout: the task's layout (slave only): its start hole and what its start-up
            motions keep clear of; ``None``: one joint move to the neutral pose, unchecked.
        noise: this arm's torque sensor noise, calibrated at rest before control
            (``startup.calibrate_at_rest``), published in its record; the master's filter
            of the slave's torque takes the slave's when coupling engages.
        passivity: the energy accounting this arm's side runs between its law and its
            safety stage (``control.link.passivity``), as in simulation; its port's energy
            travels in the record (``energy_out``) to the other arm's port.
        keepout: what the master's move to the neutral pose keeps clear of (its table,
            its base, the person's side: ``Keepout.of_master``); ``None``: unchecked.
        autoconfirm: give the console's word for every start-up motion at once (the
            simulation's option: its operator needs no word that its hands are off).
        descent: the slave's descent into the start hole (``startup.start_hole_descent``
            for this arm's model, neutral pose, layout and start-up), when planned
            already: the simulation plans it once for all the loops it builds;
            ``"plan"``: planned here (its IK takes a few milliseconds).
        registered: whether ``layout``'s start hole was registered on this table
            (``task.registration``). Unregistered, a slave whose neutral pose is in the
            start hole stops at the approach pose above it (its neutral pose then) and
            never descends; the lab's processes give the master that pose too
            (``unregistered_neutral``), so that the arms couple above the board.
    """

    def __init__(
        self,
        role: str,
        driver: ArmDriver,
        coupling: CouplingConfig,
        startup: StartupConfig,
        neutral_q: np.ndarray,
        dt: float = 0.001,
        obstacles: np.ndarray = (),
        layout: TaskLayout | None = None,
        noise: KalmanNoise | None = None,
        passivity: PassivityMode | str = PassivityMode.OFF,
        keepout: Keepout | None = None,
        registered: bool = True,
        autoconfirm: bool = False,
        descent: VerticalDescent | None | str = "plan",
    ) -> None:
        self.role = role
        self.autoconfirm = autoconfirm
        #: This arm's calibrated sensor noise (``None``: not calibrated).
        self.noise = noise
        #: Where the master's torque filter took its noise from ("configured" until the
        #: slave's calibration is taken when coupling engages).
        self.filter_noise = "configured"
        self.driver = driver
        self.side: MasterSide | SlaveSide
        if role == "master":
            self.side = MasterSide(driver.model, coupling, dt, obstacles)
        else:
            self.side = SlaveSide(driver.model, coupling, dt)
        self.safety = self.side.safety
        #: The link settings this arm runs on, counted from 0 (as its process started;
        #: ``set_link``): a port takes the other's energy only from a record of the same.
        self.link_sets = 0
        self._dt = dt
        self._set_port(passivity, dt)
        self.startup = startup
        self.neutral_q = np.asarray(neutral_q, dtype=float)
        #: The joint position limits of the robot this arm is (``driver.robot_type``).
        self.joint_limits = JointLimits.of(getattr(driver, "robot_type", "panda"))
        self.safety.set_joint_limits(self.joint_limits)
        self.joint_limits.check_pose(self.neutral_q, JOINT_MARGIN, f"{role}'s neutral pose")
        #: The start-up motion waiting for the console's confirmation (``NONE``: none).
        self.awaiting = Motion.NONE
        self._confirmed = False
        self._stage = ""
        self._check: PathCheck | None = None
        self._goal: np.ndarray | None = None
        self._keepout: Keepout | None = None
        self._descent: VerticalDescent | None = None
        self._points = ARM_POINTS
        #: The task's layout the slave's motions keep clear of (``None``: the master's,
        #: or unchecked); ``set_layout`` changes its obstacles.
        self.layout = layout if role == "slave" else None
        self._layout_seen = 0.0  # the master record's layout_version last taken
        self._recheck: PathCheck | None = None  # the rest of a motion under way, anew
        self._q: np.ndarray | None = None  # the joint angles of the latest state
        #: The factor the master cap scaled this tick's torque by (1: it did not bite).
        self.cap_scale = 1.0
        self._push: PushWatch | None = None
        self._tick_s = dt
        if role == "master":
            self._keepout, self._points = keepout, MASTER_POINTS
            self._push = PushWatch(startup.push_torque)
        if layout is not None and role == "slave":
            self._keepout = Keepout.of(layout, startup.clearance)
            # a neutral pose elsewhere (a lab file's own) is reached by the approach alone
            if descent == "plan":
                descent = start_hole_descent(
                    driver.model, self.neutral_q, layout, startup, self.joint_limits, JOINT_MARGIN
                )
            assert descent is None or isinstance(descent, VerticalDescent)
            self._descent = descent
            if self._descent is not None and not registered:
                # an unregistered start hole is not descended into: the approach pose
                # above it is this arm's neutral pose (``unregistered_neutral``)
                self.neutral_q, self._descent = self._descent.q_top, None
        self._kp = np.asarray(startup.hold_kp, dtype=float)
        self._kd = np.asarray(startup.hold_kd, dtype=float)
        self._align_kp = np.asarray(coupling.slave.kp, dtype=float)
        self._align_kd = np.asarray(coupling.slave.kd, dtype=float)
        self.watch = ArmWatch(
            startup.min_success_rate, startup.success_rate_ticks, startup.lost_command_s
        )
        self.phase = Phase.TO_NEUTRAL
        self.reached_neutral = False
        self.resets_seen = 0
        #: Why the start-up failed or the arm stopped, empty while all is well.
        self.reason = ""
        #: The last coupled output (``None`` outside COUPLED), for telemetry.
        self.output: MasterOutput | SlaveOutput | None = None
        self._since: float | None = None
        self._move: JointMove | None = None
        self._align: AlignWalk | None = None
        self._hold_q = self.neutral_q
        self._peer_seen = False
        self._peer_tick = -1.0
        # Robot time in whole microseconds: sums of 1 ms in floats drift past 20 ms.
        self._stale_us = 0
        self._peer_recovering_us = 0
        self.dt = dt
        #: This arm's robot clock [s]: the robot time its states have added up to.
        self.clock = 0.0
        self._steps = 0
        #: True from a reset of an arm with robot errors until its recovery has run.
        self.recovering = False
        self._recover_wait = False
        self._sent: np.ndarray | None = None
        self._echoes = bool(getattr(driver, "echoes_commands", False))
        self._timed = hasattr(driver, "elapsed")  # its states carry their robot time
        #: The other arm's records are never written again once delivered (the lockstep
        #: carrier's are copies of their own): its packets may view them, not copy.
        self.private_peer = False
        self._bits_of: tuple[Fault, ...] | None = None
        self._bits = 0
        self._slow_link_ticks = 0

    # -- operator words ----------------------------------------------------------------

    def estop(self) -> None:
        """Latch the e-stop: damped stop until ``reset``."""
        self.safety.estop()

    def latch(self, fault: Fault, reason: str) -> None:
        """Latch ``fault`` found outside the tick's own checks (a library error, a lost
        grasp), with its reason; the first reason is kept."""
        self._fault(fault, reason)

    def confirm(self, motion: Motion) -> bool:
        """The console's word for ``motion``: start it if this arm waits for it (True);
        a word for another motion, none awaited or a latched stop changes nothing (False)."""
        if motion is Motion.NONE or motion is not self.awaiting or self.safety.faults:
            return False
        self._confirmed = True
        return True

    def reset(self, state: ArmState, now: float, resets: int) -> None:
        """The operator's explicit recovery: clear the robot's errors if it has any, clear
        the latched faults and start again from the neutral move or the align phase."""
        self.resets_seen = resets
        if not state.ok:
            # libfranka's recovery blocks for a while: it runs at the next tick, once
            # this tick's record has told the other arm not to count the silence.
            self.recovering = True
            self._recover_wait = True
        self.safety.reset()
        self.reason = ""
        self._again(Phase.ALIGN if self.reached_neutral else Phase.TO_NEUTRAL, state)

    def realign(self, state: ArmState) -> None:
        """ALIGN again from where the arm stands, every latched fault kept: for a simulated
        arm a trial's start has placed at its neutral pose (``sim.lab_arm``), as the
        simulation places its own (``SimSession``)."""
        self._again(Phase.ALIGN, state)

    def _again(self, phase: Phase, state: ArmState) -> None:
        """Start over at ``phase`` from ``state``: no motion, walk or check under way."""
        self._recheck = None
        self.watch.reset()
        self._enter(phase, self.clock)
        self._hold_q = state.q.copy()
        self._move = None
        self._align = None
        self._sent = None
        self._stage = ""
        self._check = None
        self._await(Motion.NONE)

    def _set_port(self, passivity: PassivityMode | str, dt: float) -> None:
        self.passivity = PassivityMode.parse(passivity)
        rate = self.safety.config.limits.rate_max
        self.side.set_port(make_port(self.passivity, dt, rate, master=self.role == "master"))

    def set_link(
        self, passivity: PassivityMode | str, watchdog_s: float, state: ArmState, count: int
    ) -> None:
        """Run on the link setting ``count`` (``cmd.SetLink``): this side's passivity port
        anew, from an empty account, and its watchdog ``watchdog_s`` [s]; every latched
        fault kept, ALIGN again from where the arm stands, as the simulation's pair rebuilt
        for a new link. The port takes the other arm's energy only from its records of the
        same setting: the other's account starts anew when it takes it."""
        self._set_port(passivity, self._dt)
        self.safety.config = dataclasses.replace(self.safety.config, watchdog_s=watchdog_s)
        self.link_sets = count
        if self.reached_neutral:
            self._again(Phase.ALIGN, state)

    def start_aligned(self, state: ArmState) -> None:
        """Begin at ALIGN from where the arm stands, as after a reset: for a loop built
        under an arm that has been at its neutral pose before (the simulation's pair
        rebuilt for a new link, ``SimSession``)."""
        self.reached_neutral = True
        self._enter(Phase.ALIGN, self.clock)
        self._hold_q = state.q.copy()
        self._stage = ""
        self._await(Motion.NONE)

    def engage(self) -> None:
        """Couple now, without the start-up or the align walk: for analyses that start
        both arms in a state of their choosing (``sim.margins``), never for an operator."""
        self.reached_neutral = True
        self._stage = ""
        self._await(Motion.NONE)
        self._enter(Phase.COUPLED, self.clock)

    # -- per tick ----------------------------------------------------------------------

    def step(self, state: ArmState, peer: np.ndarray | None, now: float) -> np.ndarray:
        """The torque [N·m], (7,), gravity excluded, to command for this tick.

        Args:
            state: this arm's state.
            peer: the other arm's latest record (``lab_link.RECORD`` layout), or ``None``.
            now: time [s] on the clock both arm processes share (``time.monotonic``).
        """
        elapsed = self._elapsed()
        self._tick_s = elapsed
        self._q = state.q
        self.clock += elapsed
        if self._since is None:
            self._since = self.clock
        if self.recovering:
            return self._recover(state)
        sent = self._sent if self._echoes else None
        if self.watch.check(state, sent, elapsed):
            detail = getattr(self.driver, "control_error", "")  # libfranka's own words
            self._fault(Fault.ARM_FAULT, f"{self.watch.reason}{': ' + detail if detail else ''}")
        near_limit = self.safety.check_joints(state.q, state.dq)
        if near_limit and not self.reason:
            self.reason = near_limit
        if peer is not None:
            self._peer_seen = True
            if self.layout is not None and peer[_F_LAYOUT] != self._layout_seen:
                self._take_layout(peer)
            peer_phase = _PHASES[int(peer[_F_PHASE])]
            in_step = int(peer[_F_RESETS]) == self.resets_seen
            peer_stopped = (peer[_F_FAULTS] != 0 and in_step) or peer_phase is Phase.FAILED
            if peer_stopped and not self.safety.faults:  # an arm stopped already says why
                self._fault(Fault.PEER_FAULT, f"the {self._peer_role} arm stopped")
        else:
            peer_phase = None
        age = self._peer_age(peer, elapsed)
        if self.phase is Phase.COUPLED:
            self._watch_link_delay(peer)
            side_now = now if peer is None else float(peer[_F_TIME]) + age
            self.output = self.side.step(state, self._packet(peer), side_now)
            self.cap_scale = getattr(self.output, "cap_scale", 1.0)
            return self._sending(self.output.tau, peer_phase, age)
        self.output = None
        if self._recheck is not None:
            self._recheck_motion()
        tau = self._startup_torque(state, peer, peer_phase, min(elapsed, _MAX_STEP_S))
        if isinstance(self.side, MasterSide):  # the hand on the handle, in every phase
            tau, self.cap_scale = self.side.cap(state.q, tau)
        peer_starting = peer_phase in (Phase.CONNECTING, Phase.TO_NEUTRAL)
        if (
            not self._peer_seen
            or self.phase is Phase.TO_NEUTRAL
            or (self.phase is Phase.AT_NEUTRAL and peer_starting)
        ):
            # The move and the wait at the neutral pose need no other arm, and one still
            # starting (connecting, sampling its sensor at rest) publishes no news: the
            # watchdog starts once both arms are at the neutral pose, from zero: the
            # silence of the other arm's start-up is not counted against it afterwards.
            age = 0.0
            self._stale_us = 0
        out = self.safety.apply(tau, state.dq, age, state.tau_J_d)
        return self._sending(out, peer_phase, age)

    # -- the task's obstacles ----------------------------------------------------------

    def set_layout(self, layout: TaskLayout) -> None:
        """The slave's keep-out from ``layout``'s obstacles (the console moved, added or
        removed one). A motion waiting for the console's word is checked again and waits
        for a new word; the rest of a motion under way is checked, and a hit latches
        ``startup`` (the damped stop) with the obstacle named. The master's obstacles
        (its virtual forces, eq. 1) are its side's (``MasterSide.set_obstacles``)."""
        if self.layout is None or self._keepout is None:
            return
        same = layout.obstacles == self.layout.obstacles
        self.layout = layout
        if same:
            return
        self._keepout = Keepout.of(layout, self.startup.clearance)
        if self._stage in ("approach?", "align?"):
            self._stage, self._check = "", None
            self._await(Motion.NONE)
        elif self._stage in ("approach", "align") and self._goal is not None:
            q = self._q if self._q is not None else self._hold_q
            if self._stage == "approach":
                path, what = joint_line(q, self._goal), "approach above the start hole"
            else:
                path, what = align_walk(q, self._goal), "align walk to the master's pose"
            self._recheck = PathCheck(
                self.driver.model,
                self._keepout,
                path,
                self.joint_limits,
                JOINT_MARGIN,
                f"rest of the {what} (an obstacle was moved)",
                self._points,
            )

    def _take_layout(self, peer: np.ndarray) -> None:
        """The obstacles of the master's record, when their version is new."""
        self._layout_seen = float(peer[_F_LAYOUT])
        if self._layout_seen == 0.0 or self.layout is None:
            return  # the record carries no layout
        try:
            obstacles = read_obstacles(peer[_F_OBSTACLES])
            layout = dataclasses.replace(self.layout, obstacles=obstacles)
        except HaptwinError as exc:
            self._fault(Fault.STARTUP, f"the master's obstacles could not be taken: {exc}")
            return
        self.set_layout(layout)

    def _recheck_motion(self) -> None:
        """Advance the check of the rest of a motion under way (``set_layout``)."""
        check = self._recheck
        if check is None or self._stage not in ("approach", "align"):
            self._recheck = None
            return
        check.advance(CHECKS_PER_TICK)
        if check.reason:
            self._fault(Fault.STARTUP, check.reason)
        if check.reason or check.passed:
            self._recheck = None

    # -- start-up ----------------------------------------------------------------------

    def _startup_torque(
        self,
        state: ArmState,
        peer: np.ndarray | None,
        peer_phase: Phase | None,
        dt: float,
    ) -> np.ndarray:
        stopped = bool(self.safety.faults)
        now = self.clock
        if self.phase is Phase.TO_NEUTRAL:
            return self._to_neutral(state, stopped, now)
        elapsed = now - (self._since if self._since is not None else now)
        if self.phase is Phase.AT_NEUTRAL or self.role == "master":
            tau = self._hold(state)
            if stopped:
                return tau
            if self.phase is Phase.AT_NEUTRAL:
                if peer_phase is not None and peer_phase >= Phase.AT_NEUTRAL:
                    self._hold_q = state.q.copy() if self.role == "master" else self._hold_q
                    self._enter(Phase.ALIGN, now)
            elif peer_phase is Phase.COUPLED:  # the master follows the slave into coupling
                self._take_peer_noise(peer)
                self._enter(Phase.COUPLED, now)
            if peer is not None and peer[_F_AWAITING] != Motion.NONE:
                self._since = now  # the other arm waits for the operator: no timeout runs
            elif elapsed > self.startup.phase_timeout_s and self.phase is not Phase.COUPLED:
                self._fault(Fault.STARTUP, f"the {self._peer_role} arm did not get ready in time")
            return tau
        # The slave in ALIGN: checked, confirmed, then its reference walks to the master.
        q_master = peer[RECORD["q"]] if peer is not None else self._hold_q
        if self._align is None:
            return self._before_align(state, q_master, stopped, now)
        walk = self._align
        tau = walk.step(state.q, state.dq, q_master, dt, stopped)
        if walk.status is AlignStatus.FAILED and not stopped:
            self._fault(Fault.STARTUP, walk.reason)
        elif walk.status is AlignStatus.ALIGNED:
            self._enter(Phase.COUPLED, now)
        return tau

    def _take_peer_noise(self, peer: np.ndarray | None) -> None:
        """The master's filter of the slave's torque (eqs. 4-5) with the noise the slave
        calibrated at rest, when its record carries one."""
        filter_ = getattr(self.side, "filter", None)
        if peer is None or filter_ is None:
            return
        r, q = peer[RECORD["noise_r"]], peer[RECORD["noise_q"]]
        if np.all(r > 0) and np.all(np.isfinite(r)) and np.all(np.isfinite(q)):
            noise = KalmanNoise(process=tuple(q.tolist()), measurement=tuple(r.tolist()))
            self.side.filter = TorqueKalmanFilter(noise, self.dt)
            self.filter_noise = "slave at rest"

    def _hold(self, state: ArmState) -> np.ndarray:
        """The joint PD holding ``_hold_q`` at rest."""
        return hold_torque(state.q, state.dq, self._hold_q, np.zeros(7), self._kp, self._kd)

    def _await(self, motion: Motion) -> None:
        self.awaiting = motion
        self._confirmed = self.autoconfirm and motion is not Motion.NONE and not self.safety.faults

    def _checking(self, what: str, motion: Motion) -> bool:
        """Advance the path check of ``what``; once it passes, wait for ``motion``'s word.
        True while the check still runs or refused (then ``startup`` is latched)."""
        check = self._check
        if check is None or check.passed:
            if self.awaiting is not motion and not self._confirmed:
                self._await(motion)
            return False
        check.advance(CHECKS_PER_TICK)
        if check.reason:
            self._fault(Fault.STARTUP, check.reason)
            return True
        return not check.passed

    def _to_neutral(self, state: ArmState, stopped: bool, now: float) -> np.ndarray:
        """TO_NEUTRAL: the checked, confirmed motions to the neutral pose."""
        elapsed = now - (self._since if self._since is not None else now)
        tol = self.startup.neutral_tolerance
        if not self._stage:
            if float(np.max(np.abs(state.q - self.neutral_q))) < tol:
                return self._at_neutral(state, now)  # nothing to move
            self._hold_q = state.q.copy()
            goal = self._descent.q_top if self._descent is not None else self.neutral_q
            self._goal = goal
            self._check = None
            if self._keepout is not None:
                path = joint_line(state.q, goal)
                what = (
                    "master's move to its neutral pose"
                    if self.role == "master"
                    else "approach above the start hole"
                )
                self._check = PathCheck(
                    self.driver.model,
                    self._keepout,
                    path,
                    self.joint_limits,
                    JOINT_MARGIN,
                    what,
                    self._points,
                )
            self._stage = "approach?"
        if stopped:
            return self._stage_torque(state, elapsed)
        if self._stage == "approach?":
            if not self._checking("approach", Motion.APPROACH) and self._confirmed:
                self._await(Motion.NONE)
                self._move = self._joint_move(state.q, self._goal)
                self._stage, self._since, elapsed = "approach", now, 0.0
        elif self._stage == "descend?" and self._confirmed:
            self._await(Motion.NONE)
            self._stage, self._since, elapsed = "descend", now, 0.0
        elif self._stage == "paused":
            return self._paused(state)
        tau = self._stage_torque(state, elapsed)
        push = self._push
        if self._stage == "approach" and push is not None:
            if push.pushed(self.side.model.external_torque(state.q, state.tau_J), self._tick_s):
                return self._pause(state)
        motion = self._move if self._stage == "approach" else self._descent
        if self._stage in ("approach", "descend") and motion is not None:
            goal = self._goal if self._stage == "approach" else self.neutral_q
            error = float(np.max(np.abs(state.q - goal)))
            if motion.done(elapsed) and error < tol:
                if self._stage == "approach" and self._descent is not None:
                    self._hold_q = self._goal
                    self._stage = "descend?"
                    self._await(Motion.DESCEND)
                else:
                    return self._at_neutral(state, now, tau)
            elif elapsed > motion.duration + self.startup.phase_timeout_s:
                where = "above the start hole" if self._stage == "approach" else "neutral pose"
                self._fault(Fault.STARTUP, f"{where} not reached (error {error:.3f} rad)")
        return tau

    def _joint_move(self, q: np.ndarray, goal: np.ndarray) -> JointMove:
        """The move from ``q`` to ``goal``; the master's at its slow speeds."""
        if self.role != "master":
            return JointMove(q, goal, self.startup.neutral_speed)
        if self._push is not None:
            self._push.reset()
        speed = min(self.startup.neutral_speed, MASTER_JOINT_SPEED_MAX)
        slowest = handle_speed_duration(self.side.model, q, goal, MASTER_HANDLE_SPEED_MAX)
        return JointMove(q, goal, speed, slowest)

    def _pause(self, state: ArmState) -> np.ndarray:
        """A push stopped the master's move: hold here, wait for the console's word."""
        self._stage = "paused"
        self._move = None
        self._hold_q = state.q.copy()
        self._await(Motion.RESUME)
        return self._hold(state)

    def _paused(self, state: ArmState) -> np.ndarray:
        """The master's paused move: while the person pushes its hold follows the hand (it
        does not push back); the console's word, given once the push has ended, starts
        the move again from where the arm stands (its path checked anew first)."""
        push = self._push
        assert push is not None
        pushed = push.pushed(self.side.model.external_torque(state.q, state.tau_J), self._tick_s)
        if pushed or not np.all(np.abs(push.tau_ext) <= push.threshold):
            self._hold_q = state.q.copy()
            self._confirmed = False  # a word while pushed is not kept for later
        elif self._confirmed or self.autoconfirm:
            self.awaiting = Motion.NONE  # the word holds for the move after the check
            self._stage = ""
        return self._hold(state)

    def _stage_torque(self, state: ArmState, elapsed: float) -> np.ndarray:
        """The PD toward the current stage's reference (a hold while waiting)."""
        if self._stage == "approach" and self._move is not None:
            q_ref, dq_ref = self._move.reference(elapsed)
        elif self._stage == "descend" and self._descent is not None:
            q_ref, dq_ref = self._descent.reference(elapsed)
        else:
            return self._hold(state)
        return hold_torque(state.q, state.dq, q_ref, dq_ref, self._kp, self._kd)

    def _at_neutral(self, state: ArmState, now: float, tau: np.ndarray | None = None) -> np.ndarray:
        self.reached_neutral = True
        self._hold_q = self.neutral_q
        self._stage = ""
        self._await(Motion.NONE)
        self._enter(Phase.AT_NEUTRAL, now)
        return self._hold(state) if tau is None else tau

    def _before_align(
        self, state: ArmState, q_master: np.ndarray, stopped: bool, now: float
    ) -> np.ndarray:
        """The slave in ALIGN before its walk: the path to the master's pose is checked,
        then the slave holds and waits for the console's word."""
        if not self._stage:
            self._goal = np.array(q_master, dtype=float)
            self._hold_q = state.q.copy()
            self._check = None
            if self._keepout is not None:
                path = align_walk(state.q, self._goal)
                what = "align walk to the master's pose"
                self._check = PathCheck(
                    self.driver.model, self._keepout, path, self.joint_limits, JOINT_MARGIN, what
                )
            self._stage = "align?"
        tau = self._hold(state)
        if stopped:
            return tau
        if self._checking("align", Motion.ALIGN):
            return tau
        if float(np.max(np.abs(q_master - self._goal))) > self.startup.align_tolerance:
            self._stage = ""  # the master moved meanwhile: check the path to where it is
            self._await(Motion.NONE)
        elif self._confirmed:
            self._await(Motion.NONE)
            self._align = AlignWalk(
                state.q,
                self._goal,
                self.startup.align_speed,
                self.startup.align_tolerance,
                self._align_kp,
                self._align_kd,
                self.startup.phase_timeout_s,
            )
            self._stage, self._since = "align", now
        return tau

    # -- helpers -----------------------------------------------------------------------

    def _elapsed(self) -> float:
        """Robot time [s] since the previous state (``dt`` at the first, or without one)."""
        self._steps += 1
        if not self._timed:
            return self.dt
        elapsed = getattr(self.driver, "elapsed", self.dt)
        if self._steps == 1 or not (isinstance(elapsed, float | int) and elapsed >= 0.0):
            return self.dt
        return float(elapsed) if np.isfinite(elapsed) else self.dt

    def _peer_age(self, peer: np.ndarray | None, elapsed: float) -> float | None:
        """Age [s] of the other arm's record on this arm's robot clock; a recovering arm's
        record does not age, for at most ``RECOVERY_MAX_S``."""
        if peer is None:
            return None
        step_us = round(elapsed * 1e6)
        if peer[_F_TICK] != self._peer_tick:
            self._peer_tick = float(peer[_F_TICK])
            self._stale_us = 0
            self._peer_recovering_us = 0
        elif peer[_F_RECOVERING] and self._peer_recovering_us < RECOVERY_MAX_S * 1e6:
            self._peer_recovering_us += step_us
        else:
            self._stale_us += step_us
        return self._stale_us / 1e6

    def _recover(self, state: ArmState) -> np.ndarray:
        """The ticks of a reset's recovery: the reset tick publishes ``recovering``, the
        next runs libfranka's recovery; both command the damped stop's zero."""
        self.output = None
        if self._recover_wait:
            self._recover_wait = False
        else:
            try:
                self.driver.recover()
            except DriverError as exc:
                self._fault(Fault.ARM_FAULT, str(exc))
            self.recovering = False
            self._since = None  # the phase's time starts after the recovery
        out = self.safety.apply(np.zeros(7), np.zeros(7), None, state.tau_J_d)
        self._sent = None
        return out

    def _sending(self, tau: np.ndarray, peer_phase: Phase | None, age: float | None) -> np.ndarray:
        """``tau`` as this tick's command: kept for the next tick's echo check, and a reason
        given to any fault latched without one."""
        self._sent = tau.copy() if self._echoes else None
        if self.safety.faults and not self.reason:
            fault = self.safety.faults[0]
            if fault is Fault.STALE_PACKET:
                self.reason = self._stale_reason(peer_phase, age)
            else:
                self.reason = _REASONS.get(fault, fault.value)
        return tau

    def _stale_reason(self, peer_phase: Phase | None, age: float | None) -> str:
        peer = self._peer_role
        if age is None:
            return f"no record from the {peer} arm"
        text = f"no news from the {peer} arm for {age * 1000:.0f} ms of this robot's clock"
        if peer_phase is Phase.CONNECTING:
            return f"{text}: the {peer} arm is still connecting (its robot not yet under control)"
        if self._peer_recovering_us >= RECOVERY_MAX_S * 1e6:
            return f"{text}: its error recovery took longer than {RECOVERY_MAX_S:.0f} s"
        return text

    @property
    def _peer_role(self) -> str:
        return "slave" if self.role == "master" else "master"

    def _enter(self, phase: Phase, now: float) -> None:
        self.phase = phase
        self._since = now
        if phase is Phase.COUPLED and isinstance(self.side, SlaveSide):
            self.side.start()  # its saturated reference starts from the master's anew

    def _watch_link_delay(self, peer: np.ndarray | None) -> None:
        """Latch ``link_delay`` when joint torque coupling runs without passivity over a
        link the other arm measures slower than ``TORQUE_DELAY_LIMIT_S`` one way for
        ``_SLOW_LINK_TICKS`` ticks in a row (a lone late record does not count)."""
        side = self.side
        if (
            peer is None
            or side.port is not None
            or not isinstance(side, MasterSide)
            or side.condition is not Condition.TORQUE
        ):
            self._slow_link_ticks = 0
            return
        delay = float(peer[_F_LINK_DELAY])
        self._slow_link_ticks = self._slow_link_ticks + 1 if delay > TORQUE_DELAY_LIMIT_S else 0
        if self._slow_link_ticks >= _SLOW_LINK_TICKS:
            self._fault(
                Fault.LINK_DELAY,
                f"the link's one-way delay is {delay * 1000:.1f} ms (above "
                f"{TORQUE_DELAY_LIMIT_S * 1000:g} ms): joint torque coupling needs passivity",
            )

    def _fault(self, fault: Fault, reason: str) -> None:
        if fault not in self.safety.faults:
            self.safety.latch(fault)
            if not self.reason:
                self.reason = reason

    def _packet(self, peer: np.ndarray | None) -> MasterPacket | SlavePacket | None:
        if peer is None:
            return None
        if not self.private_peer:
            peer = peer.copy()  # the shared-memory reader's buffer is rewritten next tick
        t = float(peer[_F_TIME])
        same_link = peer[_F_LINK_SETS] == self.link_sets
        energy = None if self.side.port is None or not same_link else peer[_F_ENERGY]
        if self.role == "master":
            return SlavePacket(
                time=t,
                q=peer[_F_Q],
                dq=peer[_F_DQ],
                tau_ext=peer[_F_TAU_EXT],
                ee_position=peer[_F_X],
                energy=energy,
                level=None if energy is None else peer[_F_LEVEL],
            )
        return MasterPacket(time=t, q=peer[_F_Q], dq=peer[_F_DQ], energy=energy)

    @property
    def fault_bits(self) -> int:
        """The latched faults as a ``FAULT_BITS`` mask."""
        faults = self.safety.faults  # the same tuple until a fault latches or clears
        if faults is not self._bits_of:
            self._bits_of, self._bits = faults, bits(faults, FAULT_BITS)
        return self._bits
