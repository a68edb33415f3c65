"""One headless trial of the paper's task: simulated operator, both sides, the world.

Runs in simulated time as fast as the machine allows and keeps every tick in memory
(``TrialRecord``); writing it to disk is the console side's job (``server.trial_log``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.teleop import Teleoperation
from haptwin.control.torque_filter import calibrate
from haptwin.errors import ConfigError
from haptwin.sim.operator import SimulatedOperator, Status
from haptwin.sim.participant import Participant
from haptwin.sim.task_plan import BOTTOM_TOLERANCE, TaskGeometry
from haptwin.sim.trial_record import TrialRecord
from haptwin.sim.world import SimConfig, TwinWorld

#: Length [s] of the sensor sample at rest from which the Kalman filter is calibrated.
CALIBRATION_S = 0.5


@dataclass(frozen=True)
class TrialSpec:
    """What to run.

    Attributes:
        condition: feedback condition.
        seed: the world's seed (sensor noise and bias).
        participant_seed: which simulated participant operates.
        max_time: simulated time limit [s].
        segment_timeout: longest a task segment may take [s].
        sim: world configuration (its ``seed`` is replaced by ``seed``).
        coupling: coupling configuration (its condition is replaced by ``condition``).
    """

    condition: Condition = Condition.TORQUE
    seed: int = 0
    participant_seed: int = 0
    max_time: float = 90.0
    segment_timeout: float = 25.0
    sim: SimConfig = field(default_factory=SimConfig)
    coupling: CouplingConfig = field(default_factory=CouplingConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "condition", Condition.parse(self.condition))
        for name in ("seed", "participant_seed"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ConfigError(name, f"must be a non-negative integer, got {value!r}")
        if not (0 < self.max_time <= 3600):
            raise ConfigError("max_time", f"must lie in (0, 3600] s, got {self.max_time}")


@dataclass
class TrialOutcome:
    """How a trial ended.

    Attributes:
        completed: the peg reached the finish hole's bottom and the puck its goal.
        reason: ``"completed"`` or why not.
        completion_time_s: time [s] at which the peg reached the finish hole's bottom.
        milestones: first time [s] each sub-goal was met, judged on the simulation.
        ticks, sim_s, wall_s: size and cost of the run.
    """

    completed: bool
    reason: str
    completion_time_s: float | None
    milestones: dict[str, float | None]
    ticks: int
    sim_s: float
    wall_s: float
    regrabs: int
    replans: int
    puck_final: list[float]
    participant: dict[str, float]
    coupling: CouplingConfig

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")


def calibrated_coupling(world: TwinWorld, coupling: CouplingConfig) -> CouplingConfig:
    """Estimate the torque filter's Q and R from the slave's sensor at rest, as the paper
    did, and return ``coupling`` carrying them. Leaves the world reset."""
    zero = np.zeros(7)
    samples = np.empty((int(CALIBRATION_S / world.timestep), 7))
    for i in range(len(samples)):
        state = world.slave.read()
        samples[i] = state.tau_J - world.slave.model.gravity(state.q)
        world.master.write(zero)
        world.slave.write(zero)
        world.step()
    world.reset()
    noise = calibrate(samples, world.timestep)
    torque = dataclasses.replace(coupling.torque, kalman=noise, calibrated=True)
    return dataclasses.replace(coupling, torque=torque)


def run_trial(spec: TrialSpec) -> tuple[TrialOutcome, TrialRecord]:
    """Run the whole task once; an interruption (Ctrl-C) keeps what was recorded."""
    world = TwinWorld(dataclasses.replace(spec.sim, seed=spec.seed))
    layout = world.config.scene.layout
    geometry = TaskGeometry(layout)
    coupling = calibrated_coupling(
        world, dataclasses.replace(spec.coupling, condition=spec.condition)
    )
    teleop = Teleoperation(
        world.master.model, world.slave.model, coupling, world.timestep, layout.obstacle_centres()
    )
    participant = Participant.draw(spec.participant_seed)
    operator = SimulatedOperator(
        participant,
        geometry,
        world.master.model,
        world.timestep,
        np.random.default_rng([spec.seed, spec.participant_seed, 7]),
        spec.segment_timeout,
    )
    record = TrialRecord()
    milestones: dict[str, float | None] = {
        "left_start_hole": None,
        "peg_at_puck_bottom": None,
        "puck_at_goal": None,
        "peg_at_finish_bottom": None,
    }
    master_gravity = world.master.model.gravity
    slave_gravity = world.slave.model.gravity
    start_top = layout.at(layout.start_hole.xy, layout.start_hole.height)[2]
    operator.start(world.master.read(), world.task_view())
    limit_ticks = round(spec.max_time / world.timestep)
    reason, wall_start = "", time.perf_counter()
    try:
        while True:
            m, s = world.master.read(), world.slave.read()
            t = m.time
            view = world.task_view()
            tau_h = operator.step(m, view)
            out = teleop.tick(m, s, t)
            world.master.write(out.master.tau)
            world.slave.write(out.slave.tau)
            world.master.apply_external(tau_h)
            o = out.master
            record.append(
                [
                    t,
                    float(operator.segment),
                    float(geometry.is_fine(view.peg_tip)),
                    m.q,
                    m.dq,
                    m.tau_J,
                    m.tau_J - master_gravity(m.q),
                    m.ee_position,
                    s.q,
                    s.dq,
                    s.tau_J,
                    s.tau_J - slave_gravity(s.q),
                    s.ee_position,
                    o.tau,
                    out.slave.tau,
                    o.real,
                    o.virtual,
                    o.mixed,
                    tau_h,
                    operator.force,
                    operator.reference,
                    o.fixture_force,
                    o.w_real,
                    o.w_virtual,
                    view.puck,
                    world.slave_contact_force(),
                ]
            )
            _note_milestones(milestones, t, view, geometry, start_top)
            if operator.status is not Status.RUNNING:
                reason = operator.reason
                break
            if not (m.ok and s.ok):
                arm, state = ("master", m) if not m.ok else ("slave", s)
                reason = f"{arm} reflex: {', '.join(state.errors)}"
                break
            if record.rows > limit_ticks:  # counted in ticks: summed floats drift
                reason = f"time limit of {spec.max_time:g} s in {operator.segment.label}"
                break
            world.step()
    except KeyboardInterrupt:
        reason = f"interrupted in {operator.segment.label}"
    wall = time.perf_counter() - wall_start

    view = world.task_view()
    finished = operator.status is Status.COMPLETED
    at_goal = geometry.puck_at_goal(view)
    if finished and not at_goal:
        distance = float(np.hypot(*(view.puck[:2] - geometry.goal_xy)))
        reason = f"peg in the finish hole but the puck is {100 * distance:.1f} cm from its goal"
    outcome = TrialOutcome(
        completed=finished and at_goal,
        reason=reason,
        completion_time_s=milestones["peg_at_finish_bottom"] if finished else None,
        milestones=milestones,
        ticks=record.rows,
        sim_s=record.rows * world.timestep,
        wall_s=wall,
        regrabs=operator.regrabs,
        replans=operator.replans,
        puck_final=[float(v) for v in view.puck],
        participant=participant.as_dict(),
        coupling=coupling,
    )
    return outcome, record


def _note_milestones(milestones, t, view, geometry, start_top) -> None:
    if milestones["left_start_hole"] is None and view.peg_tip[2] > start_top:
        milestones["left_start_hole"] = t
    if (
        milestones["peg_at_puck_bottom"] is None
        and geometry.peg_in_puck(view)
        and view.peg_tip[2] - view.puck_bottom[2] < BOTTOM_TOLERANCE
    ):
        milestones["peg_at_puck_bottom"] = t
    if milestones["puck_at_goal"] is None and geometry.puck_at_goal(view):
        milestones["puck_at_goal"] = t
    if milestones["peg_at_finish_bottom"] is None and geometry.peg_at_finish_bottom(view):
        milestones["peg_at_finish_bottom"] = t
