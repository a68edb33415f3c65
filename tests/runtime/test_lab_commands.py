"""Console commands on real arms: what the master's process takes and what it refuses,
and the trial it runs on the slave's joint angles as the lab link brings them."""

import numpy as np
import pytest

from haptwin.control.arm.ik import solve_ik
from haptwin.control.arm.latched import StopLatched
from haptwin.control.arm.safety import Fault
from haptwin.control.config import CouplingConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import ERROR_BITS, FAULT_BITS, TrialState, bits
from haptwin.control.ipc.refusal import CommandRefused
from haptwin.control.link.teleop import Teleoperation
from haptwin.errors import HaptwinError
from haptwin.runtime.lab_commands import LabCommands
from haptwin.task.trial import TrialRefused


@pytest.fixture
def lab(world):
    layout = world.layout
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        CouplingConfig(),
        world.timestep,
        layout.obstacle_centres(),
    )
    return LabCommands(teleop.master, layout)


def test_condition_and_obstacles_act_on_the_master_side(lab):
    lab.apply(cmd.SetCondition("position"))
    assert lab.master.condition.value == "position"
    assert lab.apply(cmd.AddObstacle("post", 0.40, 0.12)) == {"layout_version": 1}
    assert "post" in [o.name for o in lab.layout.obstacles]


def test_refused_commands_change_nothing(lab):
    before = (lab.layout, lab.layout_version)
    with pytest.raises(HaptwinError, match="exists already"):
        lab.apply(cmd.AddObstacle(lab.layout.obstacles[0].name, 0.4, 0.1))
    with pytest.raises(CommandRefused, match="real arms do not have"):
        lab.apply(cmd.SetAutopilot(True))
    with pytest.raises(CommandRefused, match="real arms do not have"):
        lab.apply(cmd.SetHandTarget(0.5, -0.3, 0.2))
    with pytest.raises(CommandRefused, match="over the network link the delay"):
        lab.apply(cmd.SetLink(delay_ms=50.0))  # no emulated link: the network's
    assert (lab.layout, lab.layout_version) == before


def test_a_link_over_the_shared_memory_is_set_unless_torque_coupling_would_lack_passivity(lab):
    taken = []
    lab.relink = lambda command: taken.append(command) or {"link": "set"}
    lab.apply(cmd.SetCondition("torque"))
    with pytest.raises(HaptwinError, match="passivity"):
        lab.apply(cmd.SetLink(delay_ms=100.0))  # torque coupling over 100 ms, unguarded
    assert not taken and lab.link_delay_s == 0.0
    assert lab.apply(cmd.SetLink(delay_ms=50.0, passivity="two-layer")) == {"link": "set"}
    assert lab.link_delay_s == pytest.approx(0.05)
    lab.trial.arm(lab.now, 90.0, 30.0)
    with pytest.raises(TrialRefused):
        lab.apply(cmd.SetLink(delay_ms=5.0))
    assert len(taken) == 1 and lab.link_delay_s == pytest.approx(0.05)  # nothing changed


def test_the_trial_query_says_no_trial_runs(lab):
    assert lab.apply(cmd.GetTrial()) == {
        "trial_id": 0,
        "state": "idle",
        "started_at": None,
        "ended_at": None,
        "reason": "",
        "latched": [],
        "max_time_s": 180.0,
    }


def test_a_latched_stop_on_either_arm_is_named_before_anything_else(world):
    layout = world.layout
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        CouplingConfig(),
        world.timestep,
        layout.obstacle_centres(),
    )
    peer: list[str] = []
    lab = LabCommands(teleop.master, layout, lambda: peer)
    peer.append("peer_fault")
    with pytest.raises(StopLatched, match="peer_fault latched on the slave — reset first"):
        lab.apply(cmd.StartTrial())
    teleop.master.safety.estop()
    with pytest.raises(StopLatched) as info:
        lab.apply(cmd.SetHandTarget(0.5, -0.3, 0.2))
    assert info.value.latched == ["estop", "peer_fault"]
    assert "the master and the slave" in str(info.value)
    assert lab.apply(cmd.GetTrial())["latched"] == ["estop", "peer_fault"]
    with pytest.raises(CommandRefused, match="real arms do not have"):
        lab.apply(cmd.SetAutopilot(False))  # nothing to refuse for the stop's sake


# -- trials ---------------------------------------------------------------------------
# The neutral pose holds the peg tip in the start hole, (0.50, -0.30, -0.088) [m]; its rim
# is at z = -0.04, the finish hole's bottom at (0.50, 0.30, -0.09), 2 mm of tolerance.


@pytest.fixture
def bench(world):
    """A lab's commands with the slave's model, the slave's joint angles for a few peg-tip
    positions (inverse kinematics from the neutral pose, peg pointing down), and a flag
    standing for the arm loop's coupling."""
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        CouplingConfig(),
        world.timestep,
        world.layout.obstacle_centres(),
    )
    peer: list[str] = []
    coupled = [True]
    lab = LabCommands(
        teleop.master, world.layout, lambda: peer, world.slave.model, lambda: coupled[0]
    )
    rest = world.slave.read()

    def q_at(tip):
        return solve_ik(world.slave.model, np.array(tip), rest.ee_rotation, rest.q, posture=rest.q)

    poses = {
        "start": rest.q,
        "above_start": q_at((0.50, -0.30, -0.03)),
        "midway": q_at((0.50, 0.00, 0.00)),
        "finish_bottom": q_at((0.50, 0.30, -0.0885)),
    }
    return lab, poses, peer, coupled


def test_a_lab_trial_arms_at_the_current_pose_runs_and_completes(bench):
    lab, q, _, _ = bench
    lab.step_trial(10.0, (), q["start"])
    np.testing.assert_allclose(lab.peg_tip, [0.50, -0.30, -0.088], atol=1e-6)
    assert lab.apply(cmd.StartTrial(max_time_s=30.0)) == {"trial_id": 1, "autopilot": False}
    assert (lab.trial.state, lab.trial.armed_at, lab.trial.max_time_s) == (
        TrialState.ARMED,
        10.0,
        30.0,
    )
    path = [(10.5, "start"), (11.0, "above_start"), (12.0, "midway"), (13.0, "finish_bottom")]
    states = [lab.step_trial(t, (), q[name]) for t, name in path]
    assert states == [
        TrialState.ARMED,
        TrialState.RUNNING,
        TrialState.RUNNING,
        TrialState.COMPLETED,
    ]
    info = lab.apply(cmd.GetTrial())
    assert (info["trial_id"], info["state"], info["started_at"], info["ended_at"]) == (
        1,
        "completed",
        11.0,
        13.0,
    )
    assert lab.trial.milestones["left_start_hole"] == 11.0
    assert lab.trial.milestones["peg_at_finish_bottom"] == 13.0
    assert lab.trial.fine  # in the finish hole


def test_a_fault_in_the_slaves_record_aborts_the_lab_trial(bench):
    lab, q, _, _ = bench
    lab.step_trial(0.0, (), q["start"])
    lab.apply(cmd.StartTrial())
    lab.step_trial(0.5, (), q["above_start"])
    stale = bits(["stale_packet"], FAULT_BITS)
    reflex = bits(["joint_position_limits_violation"], ERROR_BITS)
    assert lab.step_trial(0.501, (), q["midway"], stale, reflex) is TrialState.ABORTED
    assert lab.trial.reason == "fault: slave stale_packet, slave joint_position_limits_violation"
    assert lab.trial.ended_at == 0.501


def test_a_master_fault_aborts_and_a_stop_latched_refuses_the_next_trial(bench):
    lab, q, _, _ = bench
    lab.step_trial(0.0, (), q["start"])
    lab.apply(cmd.StartTrial())
    lab.master.safety.latch(Fault.OVERRUN)
    lab.step_trial(0.001, lab.master.safety.faults, q["start"])
    assert lab.trial.reason == "fault: master overrun"
    with pytest.raises(StopLatched, match="overrun latched"):
        lab.apply(cmd.StartTrial())
    assert lab.trial.id == 1


def test_the_consoles_words_end_a_lab_trial_with_their_reason(bench):
    lab, q, _, _ = bench
    lab.step_trial(1.0, (), q["start"])
    lab.apply(cmd.StartTrial())
    lab.estopped()
    assert (lab.trial.state, lab.trial.reason, lab.trial.ended_at) == (
        TrialState.ABORTED,
        "e-stop",
        1.0,
    )
    lab.reset()  # after an end: idle
    assert (lab.trial.state, lab.trial.reason) == (TrialState.IDLE, "")
    lab.apply(cmd.StartTrial())
    lab.step_trial(2.0, (), q["above_start"])
    lab.reset()  # while running: aborted, so the recorder sees the end
    assert (lab.trial.state, lab.trial.reason) == (TrialState.ABORTED, "reset")


def test_a_lab_trial_waits_for_coupling_and_for_the_slave(bench, world):
    lab, q, _, coupled = bench
    with pytest.raises(CommandRefused, match="no record from the slave yet"):
        lab.apply(cmd.StartTrial())
    lab.step_trial(0.0, (), None)  # still no record
    with pytest.raises(CommandRefused, match="no record from the slave yet"):
        lab.apply(cmd.StartTrial())
    lab.step_trial(0.001, (), q["start"])
    coupled[0] = False
    with pytest.raises(CommandRefused, match="not coupled yet"):
        lab.apply(cmd.StartTrial())
    coupled[0] = True
    lab.apply(cmd.StartTrial())
    with pytest.raises(TrialRefused, match="trial 1 is armed; stop it first"):
        lab.apply(cmd.StartTrial())
    lab.apply(cmd.StopTrial("enough"))
    assert lab.apply(cmd.GetTrial())["reason"] == "enough"
    with pytest.raises(TrialRefused, match="no trial is running"):
        lab.apply(cmd.StopTrial())
    unmodelled = LabCommands(lab.master, world.layout)
    unmodelled.step_trial(0.0, (), q["start"])
    with pytest.raises(CommandRefused, match="no model of the slave"):
        unmodelled.apply(cmd.StartTrial())


def test_an_obstacle_edit_moves_the_trials_geometry_with_the_layout(bench):
    lab = bench[0]
    lab.apply(cmd.AddObstacle("post", 0.40, 0.12))
    assert lab.trial.geometry.layout is lab.layout
