"""The slave's start-up motions with the task layout: confirmed, checked, vertical."""

import numpy as np
import pytest

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.arm.ik import solve_ik
from haptwin.control.arm.neutral import READY_Q, downward_rotation, neutral_q
from haptwin.control.arm.path_check import Keepout, PathCheck, align_walk, joint_line
from haptwin.control.arm.safety import Fault
from haptwin.control.arm.startup import VerticalDescent
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc.lab_link import RECORD, Motion, Phase
from haptwin.control.lab_config import StartupConfig
from haptwin.control.limits import JointLimits
from haptwin.sim.scene import SceneConfig
from haptwin.sim.world import arm_models
from haptwin.task.layout import TaskLayout
from tests.control.test_arm_loop import FakeDriver, record, state

LAYOUT = TaskLayout()
PANDA = JointLimits.of("panda")


@pytest.fixture(scope="module")
def slave_model():
    return arm_models(SceneConfig())["slave"]


@pytest.fixture(scope="module")
def neutral(slave_model):
    return neutral_q(LAYOUT, slave_model)


def tip_at(model, xy, height, q0=READY_Q):
    """Joint angles with the peg tip at ``xy``, ``height`` above the table, pointing down."""
    return solve_ik(model, LAYOUT.at(xy, height), downward_rotation(model), q0, max_iters=3000)


def run(loop, q, peer_q, peer_phase, ticks, confirm=(), track=True, t=0.0):
    """Step ``loop`` ``ticks`` times from ``q``; the arm follows the motions' references
    exactly; each motion in ``confirm`` gets the console's word when it is awaited.
    Returns (q, t, the motions awaited in order)."""
    awaited = []
    for _ in range(ticks):
        t += 0.001
        if loop.awaiting is not Motion.NONE and (not awaited or awaited[-1] != loop.awaiting):
            awaited.append(loop.awaiting)
        if loop.awaiting in confirm:
            assert loop.confirm(loop.awaiting)
        loop.step(state(q, t), record(peer_q, t, peer_phase), t)
        elapsed = loop.clock - loop._since
        if track and loop._stage == "approach":
            q = loop._move.reference(elapsed)[0]
        elif track and loop._stage == "descend":
            q = loop._descent.reference(elapsed)[0]
    return q, t, awaited


def test_the_slave_goes_above_the_start_hole_then_down_each_motion_on_the_console_s_word(
    slave_model, neutral
):
    loop = ArmLoop(
        "slave", FakeDriver(slave_model), CouplingConfig(), StartupConfig(), neutral, layout=LAYOUT
    )
    # without a word the slave holds where it stands, however long
    q, t, awaited = run(loop, READY_Q, neutral, Phase.TO_NEUTRAL, 3000)
    np.testing.assert_array_equal(q, READY_Q)
    assert awaited == [Motion.APPROACH] and loop.phase is Phase.TO_NEUTRAL
    assert not loop.confirm(Motion.DESCEND) and not loop.confirm(Motion.ALIGN)
    # the approach ends with the tip above the start block, then waits again
    q, t, awaited = run(loop, q, neutral, Phase.TO_NEUTRAL, 12000, (Motion.APPROACH,), t=t)
    assert awaited == [Motion.APPROACH, Motion.DESCEND]
    tip = slave_model.ee_pose(q)[0]
    block_top = LAYOUT.table_height + LAYOUT.start_hole.height
    np.testing.assert_allclose(tip, [*LAYOUT.start_hole.xy, block_top + 0.03], atol=2e-3)
    # the descent: straight down into the hole, the tip never off the hole's axis
    tips = []
    for _ in range(12000):
        t += 0.001
        if loop.awaiting is Motion.DESCEND:
            loop.confirm(Motion.DESCEND)
        loop.step(state(q, t), record(neutral, t, Phase.TO_NEUTRAL), t)
        if loop._stage == "descend":
            q = loop._descent.reference(loop.clock - loop._since)[0]
            tips.append(slave_model.ee_pose(q)[0])
        if loop.phase is Phase.AT_NEUTRAL:
            break
    assert loop.phase is Phase.AT_NEUTRAL and loop.reached_neutral and not loop.safety.faults
    tips = np.array(tips)
    assert np.max(np.linalg.norm(tips[:, :2] - LAYOUT.start_hole.xy, axis=1)) < 1e-3
    assert np.all(np.diff(tips[:, 2]) <= 1e-9)  # only ever down
    assert tips[-1, 2] == pytest.approx(
        LAYOUT.table_height + LAYOUT.start_hole.bottom_z + 0.002, abs=1e-3
    )


def test_the_descent_is_a_vertical_line_checked_by_ik_at_its_points(slave_model, neutral):
    descent = VerticalDescent(slave_model, neutral, 0.08, 0.005, 0.02, PANDA, 0.05)
    assert len(descent.points) == 17  # every 5 mm over 80 mm
    bottom = slave_model.ee_pose(neutral)[0]
    for t in np.linspace(0.0, descent.duration, 41):
        tip = slave_model.ee_pose(descent.reference(t)[0])[0]
        assert np.linalg.norm(tip[:2] - bottom[:2]) < 1e-3
    assert descent.duration == pytest.approx(1.875 * 0.08 / 0.02)
    np.testing.assert_allclose(descent.reference(descent.duration)[0], neutral)
    # an FR3 cannot hold this neutral pose's wrist: its joint 6 limit is 4.5169, a line
    # whose points need a wrist beyond it is refused before it runs
    tight = JointLimits(
        "fr3-like", PANDA.lower, (*PANDA.upper[:5], neutral[5] + 0.01, PANDA.upper[6])
    )
    with pytest.raises(Exception, match="descent point .* joint 6"):
        VerticalDescent(slave_model, neutral, 0.08, 0.005, 0.02, tight, 0.05)


def test_an_align_walk_through_the_table_is_refused_naming_it(slave_model, neutral):
    slave = ArmLoop(
        "slave", FakeDriver(slave_model), CouplingConfig(), StartupConfig(), neutral, layout=LAYOUT
    )
    slave.phase, slave.reached_neutral = Phase.ALIGN, True  # after a reset
    above = tip_at(slave_model, (0.45, 0.0), 0.10)
    # the master was left where the slave's peg would be 2 cm into the table
    master = tip_at(slave_model, (0.45, 0.0), -0.02, above)
    q, t, awaited = run(slave, above, master, Phase.ALIGN, 2000, (Motion.ALIGN,))
    assert awaited == [] and slave._align is None  # never offered, never walked
    assert slave.safety.faults == (Fault.STARTUP,)
    assert slave.reason.startswith("align walk to the master's pose refused: the peg tip would")
    assert "from the table (clearance 10 mm)" in slave.reason
    np.testing.assert_array_equal(q, above)


def test_an_align_walk_past_an_obstacle_is_refused_and_a_clear_one_is_offered(slave_model):
    keepout = Keepout.of(LAYOUT)
    o = LAYOUT.obstacles[1]  # obstacle_2 at (0.56, 0.06), 6 cm tall
    start = tip_at(slave_model, (o.xy[0], o.xy[1] - 0.12), 0.03)
    through = tip_at(slave_model, (o.xy[0], o.xy[1] + 0.12), 0.03, start)
    reason = PathCheck(slave_model, keepout, align_walk(start, through), PANDA, 0.05, "walk").run()
    assert "from obstacle obstacle_2" in reason
    over = tip_at(slave_model, (o.xy[0], o.xy[1] + 0.12), 0.15, start)
    high = tip_at(slave_model, (o.xy[0], o.xy[1] - 0.12), 0.15, start)
    assert PathCheck(slave_model, keepout, joint_line(high, over), PANDA, 0.05, "walk").run() == ""


def test_the_peg_may_stand_in_its_hole_but_not_pass_through_the_block(slave_model, neutral):
    keepout = Keepout.of(LAYOUT)
    assert (
        PathCheck(slave_model, keepout, joint_line(neutral, neutral), PANDA, 0.05, "hold").run()
        == ""
    )
    beside = tip_at(
        slave_model, (LAYOUT.start_hole.xy[0] + 0.03, LAYOUT.start_hole.xy[1]), 0.03, neutral
    )
    reason = PathCheck(slave_model, keepout, joint_line(beside, beside), PANDA, 0.05, "hold").run()
    assert "the start hole block" in reason


def test_a_master_does_not_time_out_while_the_slave_waits_for_the_operator(slave_model, neutral):
    cfg = StartupConfig(phase_timeout_s=0.5)
    master = ArmLoop("master", FakeDriver(slave_model), CouplingConfig(), cfg, neutral)
    master.phase, master.reached_neutral = Phase.ALIGN, True
    t = 0.0
    for _ in range(1500):  # 1.5 s, three timeouts' worth
        t += 0.001
        peer = record(neutral, t, Phase.ALIGN)
        peer[RECORD["awaiting"]] = Motion.ALIGN
        master.step(state(neutral, t), peer, t)
    assert not master.safety.faults
    for _ in range(600):  # the slave no longer waits and does not couple: the timeout runs
        t += 0.001
        master.step(state(neutral, t), record(neutral, t, Phase.ALIGN), t)
    assert master.safety.faults == (Fault.STARTUP,)
    assert master.reason == "the slave arm did not get ready in time"


@pytest.mark.parametrize(
    "name, value",
    [
        ("approach_height", 0.0),
        ("descent_speed", 0.5),
        ("descent_step", -0.01),
        ("clearance", 0.2),
        ("push_torque", (8.0,) * 6),
        ("push_torque", (8.0,) * 6 + (0.0,)),
        ("push_torque", (8.0,) * 6 + (float("nan"),)),
    ],
)
def test_the_start_up_motion_settings_are_checked(name, value):
    from haptwin.errors import ConfigError

    with pytest.raises(ConfigError, match=f"startup.{name}"):
        StartupConfig(**{name: value})


def test_unregistered_layout_stops_at_approach_height_and_a_registered_one_descends(
    slave_model, neutral
):
    from haptwin.control.arm.safety import JOINT_MARGIN
    from haptwin.control.arm.startup import unregistered_neutral
    from haptwin.task.registration import registered

    loop = ArmLoop(
        "slave",
        FakeDriver(slave_model),
        CouplingConfig(),
        StartupConfig(),
        neutral,
        layout=LAYOUT,
        registered=False,
    )
    every = (Motion.APPROACH, Motion.DESCEND)
    q, t, awaited = run(loop, READY_Q, neutral, Phase.TO_NEUTRAL, 12000, every)
    # one motion only: the approach; the arm is at its neutral pose above the block
    assert awaited == [Motion.APPROACH] and loop.phase is Phase.AT_NEUTRAL
    assert loop._descent is None and not loop.safety.faults
    tip = slave_model.ee_pose(q)[0]
    block_top = LAYOUT.table_height + LAYOUT.start_hole.height
    np.testing.assert_allclose(tip, [*LAYOUT.start_hole.xy, block_top + 0.03], atol=2e-3)
    # the master's process takes the same pose, so that the arms couple above the board
    master_neutral = unregistered_neutral(
        slave_model, neutral, LAYOUT, StartupConfig(), PANDA, JOINT_MARGIN
    )
    np.testing.assert_allclose(master_neutral, loop.neutral_q, atol=1e-9)
    # the peg guided into the hole and registered there: the next start descends
    bottom = slave_model.ee_pose(neutral)[0]
    measured = registered(LAYOUT, "start_hole", bottom)
    again = ArmLoop(
        "slave",
        FakeDriver(slave_model),
        CouplingConfig(),
        StartupConfig(),
        neutral,
        layout=measured,
        registered=True,
    )
    q, t, awaited = run(again, READY_Q, neutral, Phase.TO_NEUTRAL, 24000, every)
    assert awaited == [Motion.APPROACH, Motion.DESCEND] and again.phase is Phase.AT_NEUTRAL
    np.testing.assert_allclose(q, neutral, atol=2e-3)
