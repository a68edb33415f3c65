"""A teleoperation session on the simulated twin: world, both arm loops, the operator's
hands, the commands that change them, and one telemetry row per tick.

Each simulated arm is a driver (``sim.driver.SimulatedFranka``) under the one arm loop
every arm runs (``control.arm.arm_loop.ArmLoop``: start-up phases, watch, safety stage,
faults latched until an explicit reset); the two loops talk over the in-process lockstep
carrier (``control.link.lockstep.ArmPair``). The simulation's conveniences are options of
that loop: ``autoconfirm`` gives the word for each start-up motion (the default; off,
the console's confirm buttons give it, as in the lab), and a trial's start places both
arms at the neutral pose, so that their loops find nothing to move and go on to align.

The control process (``runtime.process``) runs it paced at 1 kHz or as fast as it can;
``sim.headless_trial`` runs it for one headless trial. Nothing here touches the disk or the web.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Generator

import numpy as np

from haptwin.control.arm.arm_record import read_task, write_task
from haptwin.control.arm.design_commands import apply_design
from haptwin.control.arm.latched import latched_faults, moves_an_arm, refuse_while_latched
from haptwin.control.arm.path_check import CHECKS_PER_TICK, Keepout, PathCheck, align_walk
from haptwin.control.arm.safety import JOINT_MARGIN, Fault
from haptwin.control.arm.startup import VerticalDescent, start_hole_descent
from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.lab_link import RECORD, Motion
from haptwin.control.ipc.layout import (
    CONDITION_CODES,
    ERROR_BITS,
    FAULT_BITS,
    FIELDS,
    INDEX,
    SLICES,
    WIDTH,
    TrialState,
    bits,
)
from haptwin.control.ipc.refusal import CommandRefused, StateRefused
from haptwin.control.lab_config import StartupConfig
from haptwin.control.laws.torque_filter import calibrate
from haptwin.control.limits import JointLimits
from haptwin.control.link.delay import LinkConfig
from haptwin.control.link.lockstep import ArmPair
from haptwin.control.link.passivity import PassivityMode, check_torque_delay
from haptwin.sim.operator_hands import Hands, OperatorHands, build_hands
from haptwin.sim.participant import Spread
from haptwin.sim.screen_view import ScreenView, check_visibility
from haptwin.sim.world import SimConfig, TwinWorld
from haptwin.task.layout import TaskLayout
from haptwin.task.layout_edit import edited_layout
from haptwin.task.plan import TaskGeometry, TaskView
from haptwin.task.trial import Trial

#: Length [s] of the sensor sample at rest from which the Kalman filter is calibrated.
CALIBRATION_S = 0.5
#: How long [s] the arms hold their pose before the sample starts.
CALIBRATION_SETTLE_S = 0.3

#: The row's vector fields from ``q_m`` to ``tau_ext_ideal_s``, in row order: adjacent in the
#: layout, so that one ``np.concatenate`` into the row writes them all.
VECTOR_FIELDS = (
    "q_m",
    "dq_m",
    "tau_J_m",
    "tau_ext_m",
    "x_m",
    "R_m",
    "q_s",
    "dq_s",
    "tau_J_s",
    "tau_ext_s",
    "x_s",
    "R_s",
    "tau_cmd_m",
    "tau_cmd_s",
    "tau_real",
    "tau_virtual",
    "tau_mixed",
    "tau_h",
    "f_h",
    "x_ref",
    "f_fixture",
    "tau_ext_true_m",
    "tau_ext_true_s",
    "tau_ext_ideal_m",
    "tau_ext_ideal_s",
)
_CONDITION_CODE = {c: CONDITION_CODES.index(c.value) for c in Condition}


def _adjacent(names: tuple[str, ...]) -> slice:
    """The row columns of ``names``, which must follow each other in ``FIELDS``."""
    order = [name for name, _ in FIELDS]
    first = order.index(names[0])
    if tuple(order[first : first + len(names)]) != names:
        raise ValueError(f"fields {names} are not adjacent in the row layout")
    return slice(SLICES[first][0], SLICES[first + len(names) - 1][1])


_VECTORS = _adjacent(VECTOR_FIELDS)
_T, _SEGMENT, _FINE = INDEX["t"], INDEX["segment"], INDEX["fine"]
_W_REAL, _W_VIRTUAL, _PUCK = INDEX["w_real"], INDEX["w_virtual"], INDEX["puck"]
_MASTER_CAP = INDEX["master_cap"]
_CONTACT, _TICK, _CONDITION = INDEX["contact_force"], INDEX["tick"], INDEX["condition"]
_TRIAL_STATE, _AUTOPILOT = INDEX["trial_state"], INDEX["autopilot"]
_TRIAL_ID = INDEX["trial_id"]
_FAULTS_M, _FAULTS_S = INDEX["faults_m"], INDEX["faults_s"]
_ERRORS_M, _ERRORS_S = INDEX["errors_m"], INDEX["errors_s"]
_FIXTURE_GAIN, _FIXTURE_DISTANCE = INDEX["fixture_gain"], INDEX["fixture_distance"]
_LAYOUT_VERSION = INDEX["layout_version"]
_TAU_J_D_M = slice(INDEX["tau_J_d_m"], INDEX["tau_J_d_m"] + 7)
_TAU_J_D_S = slice(INDEX["tau_J_d_s"], INDEX["tau_J_d_s"] + 7)
_TRIAL_CLOCK = INDEX["trial_clock"]
_PHASE_M, _PHASE_S = INDEX["phase_m"], INDEX["phase_s"]
_AWAITING_M, _AWAITING_S = INDEX["awaiting_m"], INDEX["awaiting_s"]
_SATURATION, _SATURATION_COUNT = INDEX["saturation_s"], INDEX["saturation_count_s"]
_R_TAU_EXT = RECORD["tau_ext"]
_Z3, _Z7 = np.zeros(3), np.zeros(7)
_Z3.flags.writeable = _Z7.flags.writeable = False


def _run_steps(steps: Generator[None, None, dict]) -> dict:
    """Run a command's steps (``SimSession.rebuild_steps``) at once; its reply data."""
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


def calibrated_coupling(world: TwinWorld, coupling: CouplingConfig) -> CouplingConfig:
    """Estimate the torque filter's Q and R from the slave's sensor at rest, as the paper
    did, and return ``coupling`` carrying them. Leaves the world reset.

    Both arms hold their start pose with the slave's PD gains (§IV-A) meanwhile: under
    a zero command an arm whose gravity-model mismatch e(q) exceeds its joints' dry
    friction would sag, and the sag's dynamics would pass for sensor noise. The sample
    starts once they have settled (``CALIBRATION_SETTLE_S``).
    """
    kp, kd = np.asarray(coupling.slave.kp), np.asarray(coupling.slave.kd)
    start = {arm.name: arm.read().q for arm in (world.master, world.slave)}
    settle = round(CALIBRATION_SETTLE_S / world.timestep)
    samples = np.empty((int(CALIBRATION_S / world.timestep), 7))
    for i in range(-settle, len(samples)):
        if i >= 0:
            state = world.slave.read()
            samples[i] = world.slave.model.external_torque(state.q, state.tau_J)
        for arm in (world.master, world.slave):
            held = arm.read()
            arm.write(kp * (start[arm.name] - held.q) - kd * held.dq)
        world.step()
    world.reset()
    noise = calibrate(samples, world.timestep)
    torque = dataclasses.replace(coupling.torque, kalman=noise, calibrated=True)
    return dataclasses.replace(coupling, torque=torque)


class SimSession:
    """Everything one tick of simulated teleoperation needs.

    Args:
        sim: the world.
        coupling: the coupling at start (calibrated here when ``calibrate``).
        participant_seed: the simulated participant whose hands hold the master.
        autopilot: start with the simulated operator driving (else the interactive hand).
        segment_timeout: the autopilot's patience per task segment [s].
        link: the simulated link's delay, jitter and loss (none when ``None``).
        passivity: the energy accounting of both sides (``control.link.passivity``).
        session_trial: which trial of the participant's session the operator is on
            (``Participant.practice``); 1: the first.
        spread: how the simulated population spreads (``Participant.draw``); ``None``:
            the cited spread.
        autoconfirm: the arm loops give themselves the word for each start-up motion;
            off, each waits for the console's (``cmd.ConfirmMotion``), as real arms do.
        startup: the lab's start-up settings both loops run (align speed and
            tolerance, hold gains, clearance, timeouts).
    """

    def __init__(
        self,
        sim: SimConfig | None = None,
        coupling: CouplingConfig | None = None,
        participant_seed: int = 0,
        autopilot: bool = False,
        calibrate: bool = True,
        segment_timeout: float = 25.0,
        link: LinkConfig | None = None,
        passivity: str = "off",
        session_trial: int = 1,
        spread: Spread | None = None,
        autoconfirm: bool = True,
        startup: StartupConfig | None = None,
        visibility: str = "direct",
    ) -> None:
        coupling = coupling or CouplingConfig()
        # torque coupling over a slow link needs passivity: refused here, before anything
        # runs, as the arm loops latch link_delay at run time (ArmLoop)
        check_torque_delay(coupling.condition, link.delay_s if link else 0.0, passivity)
        self.link, self.passivity = link, passivity
        self.autoconfirm = autoconfirm
        self.startup = startup or StartupConfig()
        self._resets = 0  # the explicit resets, as the lab link counts them
        self._descent: VerticalDescent | None | str = "plan"
        self.session_trial = session_trial
        self.spread = spread
        self._hands_built = 0  # each new operator draws its own trial-to-trial variation
        self.world = TwinWorld(sim)
        coupling = coupling or CouplingConfig()
        self.coupling = calibrated_coupling(self.world, coupling) if calibrate else coupling
        self.segment_timeout = segment_timeout
        self.layout: TaskLayout = self.world.layout
        self.layout_version = 0
        self.row = np.zeros(WIDTH)
        self._vectors = self.row[_VECTORS]
        self._masks: dict[tuple[tuple[str, ...], tuple[str, ...]], int] = {}
        self.tick_count = 0
        #: The trial state machine, judged on the slave's measured peg tip (``task.trial``).
        self.trial = Trial(TaskGeometry(self.layout))
        self.hands: OperatorHands | None = None  # from the first _install on
        self._seen_view: TaskView | None = None  # the slave's task as the person saw it
        #: ``"screen"``: the person watches the participant screen (``sim.screen_view``).
        self.visibility = check_visibility(visibility)
        self._screen = ScreenView(self.world.timestep) if visibility == "screen" else None
        self._build(participant_seed, autopilot, self.coupling)
        self.last_states = (self.world.master.read(), self.world.slave.read())
        self.last_view = self.world.task_view()
        self._release_hands()

    # -- set-up ----------------------------------------------------------------------

    def _build(self, participant_seed: int, autopilot: bool, coupling: CouplingConfig) -> None:
        """New sides and hands for ``coupling`` and the participant, at once."""
        self._install(self._new_pair(coupling), self._new_hands(participant_seed), autopilot)

    def _new_pair(
        self, coupling: CouplingConfig, link: LinkConfig | None = None, passivity: str = ""
    ) -> ArmPair:
        """Both arm loops, for ``coupling``, on ``link`` with ``passivity`` (by default the
        session's own; nothing of the running loops changes)."""
        w = self.world
        if self._descent == "plan":  # once: the start hole does not move with obstacles
            limits = JointLimits.of("panda")
            self._descent = start_hole_descent(
                w.slave.model, w.neutral_q, self.layout, self.startup, limits, JOINT_MARGIN
            )
        pair = ArmPair.build(
            w.master,
            w.slave,
            coupling,
            self.startup,
            w.neutral_q,
            w.timestep,
            self.layout,
            link=link if link is not None else self.link,
            passivity=passivity or self.passivity,
            autoconfirm=self.autoconfirm,
            descent=self._descent,
        )
        for loop in pair.loops:
            # the simulation places its arms at the neutral pose itself (at the start and
            # at a trial's): a reset aligns from where they stand, as a real pair's does
            # once it has been there
            loop.reached_neutral = True
        return pair

    def link_status(self) -> dict:
        """The simulated link's settings: delay and jitter [ms], loss, passivity mode."""
        return {**(self.link or LinkConfig()).settings(), "passivity": self.passivity}

    def _new_hands(self, participant_seed: int) -> Hands:
        """The participant's simulated operator and interactive hand (not yet installed)."""
        w = self.world
        built, self._hands_built = self._hands_built, self._hands_built + 1
        return build_hands(
            w.master,
            self.layout,
            w.config.seed,
            participant_seed,
            built,
            self.spread,
            self.segment_timeout,
            self.session_trial,
        )

    def _install(self, pair: ArmPair, hands: Hands, autopilot: bool) -> None:
        """Run from now on with ``pair`` and ``hands``; the operator starts (and plans
        its slide) when coupling engages (``_take_hold``)."""
        self.pair = pair
        pair.set_layout(self.layout, self.layout_version)
        self.participant_seed = hands.participant_seed
        hands.operator.set_round_trip(2 * self.link.delay_s if self.link is not None else 0.0)
        if self.hands is None:
            self.hands = OperatorHands(self.world.master, hands, autopilot)
        else:
            self.hands.install(hands, autopilot)
        # the hands' parts, under the names the control process and headless trials read
        self.operator, self.geometry = self.hands.operator, self.hands.geometry

    @property
    def autopilot(self) -> bool:
        """The simulated operator drives the master (else the interactive hand holds it)."""
        return self._hands.autopilot

    @property
    def _hands(self) -> OperatorHands:
        assert self.hands is not None
        return self.hands

    def _current_coupling(self) -> CouplingConfig:
        m = self.pair.master
        return dataclasses.replace(
            self.coupling, condition=m.condition, weights=m.weights.target, fixture=m.fixture
        )

    def reset(self) -> None:
        """The operator's explicit reset, as on a real pair (``ArmLoop.reset``): the arms'
        errors recovered, faults cleared, and the align phase from where the arms stand
        (they are not moved to the neutral pose; a trial's start does that, and so does a
        reset from where the path check refuses the walk: the lab's experimenter would
        guide the arms apart by hand, the simulation places them instead). Condition,
        weights, fixtures, obstacles and the puck stay. A trial still armed or running is
        aborted first (reason "reset"), so its end is seen and recorded; otherwise the
        trial goes idle."""
        _run_steps(self.rebuild_steps(cmd.Reset()))

    def rebuild_steps(
        self, command: cmd.Reset | cmd.StartTrial | cmd.SetLink
    ) -> Generator[None, None, dict]:
        """``command`` (a Reset, a StartTrial or a SetLink) in steps of a few hundred µs,
        for the control loop to run in the slack of successive ticks (``runtime.process``).

        The first step refuses (``HaptwinError``) before anything changes. The arms go on
        under the running sides until the last step, which swaps in the new ones; its
        return value is the command's reply data. ``_run_steps`` runs them all at once."""
        link, passivity = self.link, self.passivity
        homing = False  # a reset that places the arms at the neutral pose
        if isinstance(command, cmd.SetLink):
            self.trial.refuse_while_live()
            link = command.link_config(self.link.seed if self.link is not None else 0)
            passivity = PassivityMode.parse(command.passivity).value
            check_torque_delay(self.pair.master.condition, link.delay_s, passivity)
            yield
            pair = self._new_pair(self._current_coupling(), link, passivity)
            yield
            # The loops change under arms that stand where they are: keep what is
            # latched, and align again, the master held, the hands off it.
            states = self.world.master.read(), self.world.slave.read()
            for old, new, state in zip(self.pair.loops, pair.loops, states, strict=True):
                new.resets_seen = old.resets_seen
                new.start_aligned(state)
                for fault in old.safety.faults:
                    new.latch(fault, old.reason)
            self.link, self.passivity = link, passivity
            self._install(pair, self._current_hands(), self.autopilot)
            self._release_hands()
            return {"link": self.link_status()}
        if isinstance(command, cmd.StartTrial):
            self._refuse_while_latched()
            self.trial.refuse_while_live()
            if command.trial_id is not None and command.trial_id == self.trial.id:
                raise StateRefused(f"trial {self.trial.id} has run already")
            seed, autopilot = command.participant_seed, bool(command.autopilot)
        else:
            m, s = self.world.master.read(), self.world.slave.read()
            check = self.walk_check(m.q, s.q)
            while not check.advance(CHECKS_PER_TICK):
                yield
            # no checked walk from where they stand (e.g. the peg in the finish hole):
            # the reset places them at the neutral pose
            refused = any(Fault.STARTUP in loop.safety.faults for loop in self.pair.loops)
            homing = refused or bool(check.reason)
            seed, autopilot = self.participant_seed, self.autopilot
        yield
        hands = self._new_hands(seed)
        yield
        pair = None
        if isinstance(command, cmd.StartTrial) or homing:
            pair = self._new_pair(self._current_coupling())  # filters restarted
            yield
        if isinstance(command, cmd.StartTrial):
            assert pair is not None
            self._to_start_pose(pair, hands, autopilot)
            return {
                "trial_id": self.arm_trial(
                    command.max_time_s, command.max_armed_s, command.trial_id
                )
            }
        ending = self.trial.abort(self.world.time, "reset")
        self._resets += 1
        if pair is not None:  # homing
            self._to_start_pose(pair, hands, autopilot, keep_faults=False, keep_trial=ending)
        else:
            states = self.world.master.read(), self.world.slave.read()
            for loop, state in zip(self.pair.loops, states, strict=True):
                loop.reset(state, state.time, self._resets)
            self._install(self.pair, hands, autopilot)
            if not ending:
                self.trial.clear()
        self._release_hands()
        return {}

    def walk_check(self, q_master: np.ndarray, q_slave: np.ndarray) -> PathCheck:
        """The path check of the slave's align walk from ``q_slave`` to ``q_master``
        against the layout (``control.arm.path_check``), not yet run: a reset advances it a
        few samples at a time (``rebuild_steps``) to see whether the arms can align from
        where they stand."""
        keepout = Keepout.of(self.layout, self.startup.clearance)
        loop = self.pair.slave_loop
        what = "align walk to the master's pose"
        path = align_walk(q_slave, q_master)
        return PathCheck(
            self.world.slave.model, keepout, path, loop.joint_limits, JOINT_MARGIN, what
        )

    def _current_hands(self) -> Hands:
        return self._hands.hands

    def _release_hands(self) -> None:
        """The hands let go of the master until coupling engages (``_take_hold``)."""
        self._hands.release()

    def _take_hold(self, master) -> None:
        """Coupling engaged: the operator's hands take hold of the master where it is."""
        self._hands.take_hold(master, self._seen(), self.world.time)

    def hold_still(self) -> None:
        """The process ends: nobody moves the hand's target any more (the console is
        gone or closing), so the operator's hand holds the master where it is, as a
        person told to stop does, and the damped stop brings the arms to rest. The
        autopilot, if on, lets go of its task for that hold."""
        self._hands.hold_still()

    def _to_start_pose(
        self,
        pair: ArmPair,
        hands: Hands,
        autopilot: bool,
        keep_faults: bool = True,
        keep_trial: bool = False,
    ) -> None:
        """Both arms placed at the neutral pose under the new ``pair`` (its loops find
        nothing to move there and go on to align) and ``hands``, trial idle (unless
        ``keep_trial``). The running loops' latched faults are carried over unless
        ``keep_faults`` is False, which only a reset passes (a trial's start refuses
        first while one is latched)."""
        old = self.pair.loops
        self.world.reset()
        for before, loop in zip(old, pair.loops, strict=True):
            loop.resets_seen = self._resets
            if keep_faults:
                for fault in before.safety.faults:
                    loop.latch(fault, before.reason)
        self._install(pair, hands, autopilot)
        if not keep_trial:
            self.trial.clear()
        self._release_hands()

    def arm_trial(
        self, max_time_s: float = 180.0, max_armed_s: float = 60.0, trial_id: int | None = None
    ) -> int:
        """Arm a new trial at the current pose (``Trial.arm``): it runs from the tick the
        peg leaves the start hole, completes at the finish hole's bottom, and is aborted
        by a stop, an e-stop, a fault on either arm, ``max_armed_s`` armed without
        starting, ``max_time_s`` of running, or the simulated operator giving up.
        Returns its id: ``trial_id`` (the console's number) or the last id plus one."""
        return self.trial.arm(self.world.time, max_time_s, max_armed_s, trial_id)

    def trial_status(self) -> dict:
        """The current (or last) trial (``Trial.status``) with the stops latched."""
        return self.trial.status(self.latched)

    # The trial's fields under the names the control process and headless trials read.
    @property
    def trial_id(self) -> int:
        """Id of the current (or last) trial; set when a restarted process resumes."""
        return self.trial.id

    @trial_id.setter
    def trial_id(self, value: int) -> None:
        self.trial.id = int(value)

    @property
    def trial_state(self) -> TrialState:
        """The trial's ``TrialState``."""
        return self.trial.state

    @property
    def trial_reason(self) -> str:
        """``"completed"``, why the trial was aborted, or ``""``."""
        return self.trial.reason

    @property
    def trial_started_at(self) -> float | None:
        """World time [s] the peg left the start hole, None before."""
        return self.trial.started_at

    @property
    def trial_ended_at(self) -> float | None:
        """World time [s] the trial ended, None before."""
        return self.trial.ended_at

    @property
    def latched(self) -> list[str]:
        """The faults latched on either arm (master's first); empty when none."""
        return latched_faults(self.pair.master.safety.faults, self.pair.slave.safety.faults)[0]

    def _refuse_while_latched(self) -> None:
        """``StopLatched`` while either arm holds a latched stop: only ``Reset`` clears it."""
        refuse_while_latched(self.pair.master.safety.faults, self.pair.slave.safety.faults)

    # -- commands (between ticks) --------------------------------------------------------

    def apply(self, command: object) -> dict:
        """Apply one command; ``HaptwinError`` (and no change) if it is refused."""
        master = self.pair.master
        if moves_an_arm(command):
            self._refuse_while_latched()
        if apply_design(master, command, self.link.delay_s if self.link is not None else 0.0):
            return {}
        match command:
            case cmd.AddObstacle() | cmd.MoveObstacle() | cmd.RemoveObstacle():
                self._set_layout(edited_layout(self.layout, command))
                return {"layout_version": self.layout_version}
            case cmd.SetHandTarget(x=x, y=y, z=z):
                self._set_hand_target(np.array([x, y, z]))
            case cmd.SetAutopilot(on=on):
                self._set_autopilot(bool(on))
            case cmd.StartTrial() | cmd.Reset() | cmd.SetLink():
                return _run_steps(self.rebuild_steps(command))
            case cmd.GetTrial():
                return self.trial_status()
            case cmd.StopTrial(reason=reason):
                self.trial.stop(self.world.time, reason)
            case cmd.EStop():
                self.pair.estop()
                self.trial.abort(self.world.time, "e-stop")
            case cmd.ConfirmMotion(phase=phase):
                motion = Motion.parse(phase)
                if not any([loop.confirm(motion) for loop in self.pair.loops]):
                    waiting = self.awaiting
                    raise StateRefused(
                        f"no arm waits for {phase}" + (f" (waiting: {waiting})" if waiting else "")
                    )
            case cmd.LinkOutage(seconds=seconds):
                self.pair.link_outage(seconds)
            case _:
                raise CommandRefused(f"unknown command {type(command).__name__}")
        return {}

    def _set_layout(self, layout: TaskLayout) -> None:
        self.world.set_obstacles(layout)
        self.layout = layout
        self._hands.set_geometry(TaskGeometry(layout))
        self.geometry = self._hands.geometry
        self.trial.set_geometry(self.geometry)
        self.layout_version += 1
        self.pair.set_layout(layout, self.layout_version)  # the slave's through the link

    def _set_hand_target(self, target: np.ndarray) -> None:
        self._hands.set_target(target, self.pair.coupled, self.world.time)

    def _set_autopilot(self, on: bool) -> None:
        self._hands.set_autopilot(on, self._seen(), self.pair.coupled)

    # -- per tick ------------------------------------------------------------------------

    def tick(self) -> np.ndarray:
        """One tick: read, step both arm loops and the hands, command, record, step.

        Returns the telemetry row of this tick (a view, rewritten next tick); the loop
        fills its health fields.
        """
        w, row, pair = self.world, self.row, self.pair
        m, s = w.master.read(), w.slave.read()
        t = m.time
        view = w.task_view()
        hands = self._hands
        coupled = pair.coupled  # the master's law, not a start-up phase, commands it
        phase_m, phase_s = int(pair.master_loop.phase), int(pair.slave_loop.phase)
        # The slave's record carries its task as its world shows it; the person sees it as
        # the link delivers that record to the master's side (with the link's delay).
        contact = w.slave_contact_force()
        write_task(pair.records[1], view, contact)
        tau_m, tau_s = pair.step(m, s, t)
        w.master.write(tau_m)
        w.slave.write(tau_s)
        seen = self._seen(view)
        if self._screen is not None:  # on the participant screen: sampled, later
            seen = self._screen.see(seen)
        # While coupled the hands push on the links they hold: a link-side torque sensor
        # feels them from the next step.
        tau_h, hand_force, hand_reference = hands.step(m, seen, coupled)
        master = pair.master
        o = pair.master_loop.output
        faults_m, faults_s = master.safety.faults, pair.slave.safety.faults
        self._step_trial(t, view, faults_m, faults_s, m, s)
        rm, rs = pair.records
        z7 = _Z7
        np.concatenate(
            (
                m.q,
                m.dq,
                m.tau_J,
                rm[_R_TAU_EXT],
                m.ee_position,
                m.ee_rotation.ravel(),
                s.q,
                s.dq,
                s.tau_J,
                rs[_R_TAU_EXT],
                s.ee_position,
                s.ee_rotation.ravel(),
                tau_m,
                tau_s,
                z7 if o is None else o.real,
                z7 if o is None else o.virtual,
                z7 if o is None else o.mixed,
                tau_h,
                hand_force,
                hand_reference,
                _Z3 if o is None else o.fixture_force,
                w.master.tau_ext_true,
                w.slave.tau_ext_true,
                w.master.tau_ext_ideal,
                w.slave.tau_ext_ideal,
            ),
            out=self._vectors,
        )
        fixture, weights = master.fixture, master.weights
        row[_T] = t
        row[_SEGMENT] = hands.segment
        row[_FINE] = 1.0 if self.trial.fine else 0.0
        row[_W_REAL] = weights.real if o is None else o.w_real
        row[_W_VIRTUAL] = weights.virtual if o is None else o.w_virtual
        row[_MASTER_CAP] = pair.master_loop.cap_scale
        row[_PUCK : _PUCK + 3] = view.puck
        row[_CONTACT] = contact
        row[_TICK] = self.tick_count
        row[_CONDITION] = _CONDITION_CODE[master.condition]
        row[_TRIAL_STATE] = int(self.trial.state)
        row[_TRIAL_ID] = self.trial.id
        row[_AUTOPILOT] = 1.0 if self.autopilot else 0.0
        row[_FAULTS_M] = self._mask(faults_m, FAULT_BITS)
        row[_FAULTS_S] = self._mask(faults_s, FAULT_BITS)
        row[_ERRORS_M] = self._mask(m.errors, ERROR_BITS)
        row[_ERRORS_S] = self._mask(s.errors, ERROR_BITS)
        row[_FIXTURE_GAIN] = fixture.gain
        row[_FIXTURE_DISTANCE] = fixture.distance
        row[_LAYOUT_VERSION] = self.layout_version
        row[_TAU_J_D_M] = m.tau_J_d
        row[_TRIAL_CLOCK] = self.trial.clock(t)
        row[_TAU_J_D_S] = s.tau_J_d
        row[_PHASE_M], row[_PHASE_S] = phase_m, phase_s
        row[_AWAITING_M] = pair.master_loop.awaiting
        row[_AWAITING_S] = pair.slave_loop.awaiting
        out_s = pair.slave_loop.output
        row[_SATURATION] = 0.0 if out_s is None else out_s.saturation
        row[_SATURATION_COUNT] = pair.slave.reference.count
        pair.write_link_telemetry(row)
        self.last_states = (m, s)
        self.last_view = view
        w.step()
        self.tick_count += 1
        if not coupled and pair.coupled:
            self._take_hold(m)
        return row

    def _seen(self, sent: TaskView | None = None) -> TaskView:
        """What the person sees of the slave's task: the slave's record as the link last
        delivered it to the master's side (the last one seen while none arrives; the
        slave's world itself before the first). ``sent``: the view this tick's record
        carries, which is what arrived when the link delivered it at once (no delay)."""
        channel = self.pair.to_master
        if sent is not None and channel.latest_seq == channel.sent_seq:
            self._seen_view = sent
            return sent
        record = channel.latest()
        view = read_task(record) if record is not None else None
        if view is not None:
            self._seen_view = view
        elif self._seen_view is None:
            return self.world.task_view()
        return self._seen_view

    @property
    def awaiting(self) -> str:
        """The start-up motions the arms wait for the console's word for ("slave: align"),
        empty when none waits."""
        return ", ".join(
            f"{loop.role}: {loop.awaiting.label}"
            for loop in self.pair.loops
            if loop.awaiting is not Motion.NONE
        )

    def _mask(self, names: tuple[str, ...], table: tuple[str, ...]) -> int:
        """``bits(names, table)``, remembered: the same few tuples come back every tick."""
        key = (names, table)
        mask = self._masks.get(key)
        if mask is None:
            mask = self._masks[key] = bits(names, table)
        return mask

    def _step_trial(self, t: float, view, faults_m, faults_s, m, s) -> None:
        """The trial's tick on the slave's measured peg tip (forward kinematics of its
        measured q, ``s.ee_position``); the puck is the simulation's. The simulated
        operator giving up aborts a running trial with its reason."""
        trial = self.trial
        was_running = trial.state is TrialState.RUNNING
        state = trial.step(
            t,
            s.ee_position,
            faults_m + m.errors,
            faults_s + s.errors,
            puck=view.puck,
            puck_bottom=view.puck_bottom,
        )
        if was_running and state is TrialState.RUNNING and self._hands.gave_up:
            trial.abort(t, self.operator.reason)
