"""The console's obstacle edits reach the slave's keep-out through the master's record."""

import dataclasses

import numpy as np
import pytest

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.neutral import READY_Q, neutral_q
from haptwin.control.arm.safety import Fault
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.lab_link import RECORD, Motion, Phase
from haptwin.control.ipc.obstacle_record import (
    SLOT,
    ObstacleRecordError,
    read_obstacles,
    write_obstacles,
)
from haptwin.control.lab_config import StartupConfig
from haptwin.errors import ConfigError
from haptwin.sim.scene import SceneConfig
from haptwin.sim.world import arm_models
from haptwin.task.layout import ObstacleConfig, TaskLayout
from haptwin.task.layout_edit import MoveObstacle, edited_layout
from tests.control.test_arm_loop import FakeDriver, record, state

LAYOUT = TaskLayout()
#: obstacle_3 stood up where the slave's approach from READY_Q passes, 20 cm above the
#: table (its tip there is about 29 cm above it).
IN_THE_WAY = MoveObstacle("obstacle_3", 0.50, -0.18, height=0.3)


@pytest.fixture(scope="module")
def slave_model():
    return arm_models(SceneConfig())["slave"]


def master_record(q, t, layout: TaskLayout, version: int) -> np.ndarray:
    """The master's record carrying ``layout``'s obstacles as layout version ``version``."""
    r = record(q, t, Phase.TO_NEUTRAL)
    write_obstacles(r[RECORD["obstacles"]], layout.obstacles)
    r[RECORD["layout_version"]] = version + 1
    return r


def slave_loop(model) -> ArmLoop:
    neutral = neutral_q(LAYOUT, model)
    return ArmLoop(
        "slave", FakeDriver(model), CouplingConfig(), StartupConfig(), neutral, layout=LAYOUT
    )


def step(loop, q, peer, ticks, t):
    for _ in range(ticks):
        t += 0.001
        peer[RECORD["time"]], peer[RECORD["tick"]] = t, round(t * 1000)
        loop.step(state(q, t), peer, t)
    return t


def test_the_obstacles_travel_in_the_record_with_their_names():
    obstacles = (
        ObstacleConfig("obstacle_1", (0.68, -0.06)),
        ObstacleConfig("post_ä_a_name_of_forty_eight_bytes_long_xxxxxxx", (0.5, 0.1), 0.05, 0.3),
    )
    field = np.full(RECORD["obstacles"].stop - RECORD["obstacles"].start, 7.0)
    write_obstacles(field, obstacles)
    assert read_obstacles(field) == obstacles
    write_obstacles(field, ())
    assert read_obstacles(field) == ()
    # a name the record cannot carry is refused where obstacles are made
    assert len(("ä" * 24).encode()) == 48
    ObstacleConfig("ä" * 24, (0.5, 0.0))
    with pytest.raises(ConfigError, match="at most 48 bytes"):
        ObstacleConfig("ä" * 24 + "x", (0.5, 0.0))
    write_obstacles(field, obstacles)
    field[SLOT + 4] = 0.5  # not a name's bytes
    with pytest.raises(ObstacleRecordError, match="slot 1"):
        read_obstacles(field)


def test_an_obstacle_moved_into_the_approach_withdraws_its_word_and_refuses_it(slave_model):
    loop = slave_loop(slave_model)
    peer = master_record(READY_Q, 0.0, LAYOUT, 0)
    t = step(loop, READY_Q, peer, 300, 0.0)
    assert loop.awaiting is Motion.APPROACH and not loop.safety.faults
    # the same obstacles again (every tick, or a record of another version): no new check
    peer = master_record(READY_Q, t, LAYOUT, 3)
    assert loop.confirm(Motion.APPROACH)
    loop._confirmed = False  # the word is kept for the next test; here only the offer
    t = step(loop, READY_Q, peer, 5, t)
    assert loop.awaiting is Motion.APPROACH and not loop.safety.faults
    # the console moves obstacle_3 into the approach's way: the offer is withdrawn, the
    # path checked anew and refused, naming the obstacle; the arm never moved
    moved = edited_layout(LAYOUT, IN_THE_WAY)
    peer = master_record(READY_Q, t, moved, 4)
    t = step(loop, READY_Q, peer, 300, t)
    assert loop.layout.obstacles == moved.obstacles
    assert loop.safety.faults == (Fault.STARTUP,)
    assert loop.reason.startswith("approach above the start hole refused:")
    assert "from obstacle obstacle_3" in loop.reason
    assert loop.awaiting is Motion.NONE and loop._move is None


def test_a_word_given_before_the_obstacle_moved_does_not_start_the_approach(slave_model):
    loop = slave_loop(slave_model)
    t = step(loop, READY_Q, master_record(READY_Q, 0.0, LAYOUT, 0), 300, 0.0)
    assert loop.confirm(Motion.APPROACH)  # given, not yet acted on
    clear = dataclasses.replace(LAYOUT, obstacles=LAYOUT.obstacles[:2])  # one removed
    t = step(loop, READY_Q, master_record(READY_Q, t, clear, 1), 1, t)
    assert loop._move is None and loop.awaiting is Motion.NONE  # checked anew first
    t = step(loop, READY_Q, master_record(READY_Q, t, clear, 1), 300, t)
    assert loop.awaiting is Motion.APPROACH and loop._move is None  # a new word is needed
    assert not loop.safety.faults


def test_an_obstacle_moved_into_an_approach_under_way_stops_it(slave_model):
    loop = slave_loop(slave_model)
    peer = master_record(READY_Q, 0.0, LAYOUT, 0)
    t = step(loop, READY_Q, peer, 300, 0.0)
    assert loop.confirm(Motion.APPROACH)
    q = READY_Q
    for _ in range(200):  # the arm follows the move's reference exactly
        t = step(loop, q, peer, 1, t)
        if loop._stage == "approach":
            q = loop._move.reference(loop.clock - loop._since)[0]
    assert loop._stage == "approach" and not loop.safety.faults
    peer = master_record(q, t, edited_layout(LAYOUT, IN_THE_WAY), 1)
    t = step(loop, q, peer, 300, t)
    assert loop.safety.faults == (Fault.STARTUP,)
    assert loop.reason.startswith(
        "rest of the approach above the start hole (an obstacle was moved) refused:"
    )
    assert "obstacle_3" in loop.reason


def test_a_record_without_a_layout_changes_nothing_and_the_master_ignores_obstacles(
    slave_model,
):
    loop = slave_loop(slave_model)
    peer = record(READY_Q, 0.0, Phase.CONNECTING)  # the master's first record: no layout
    step(loop, READY_Q, peer, 300, 0.0)
    assert loop.layout is LAYOUT and loop.awaiting is Motion.APPROACH
    master = ArmLoop("master", FakeDriver(slave_model), CouplingConfig(), StartupConfig(), READY_Q)
    step(master, READY_Q, master_record(READY_Q, 0.0, edited_layout(LAYOUT, IN_THE_WAY), 1), 5, 0)
    assert master.layout is None and not master.safety.faults
