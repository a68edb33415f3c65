"""The test-only scripted hand: bounded, invisible in the echo."""

import numpy as np
import pytest

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.ipc.layout import TrialState
from haptwin.control.model import ArmModel
from haptwin.errors import ConfigError
from haptwin.runtime.arm_process import LoopView
from tests.helpers.scripted_hand import HandScript, ScriptedHandDriver

Q = np.array([-0.3, 0.0, 0.0, -2.2, 0.0, 2.2, 0.5])


def test_a_script_with_no_path_a_bad_point_or_a_strong_hand_is_refused():
    assert HandScript([[0.4, 0.0, 0.3]], segment_s=2.0).waypoints == ((0.4, 0.0, 0.3),)
    for bad in ([], [[0, 0]], [[0.4, float("nan"), 0.3]]):
        with pytest.raises(ConfigError, match="hand script.waypoints"):
            HandScript(bad)
    with pytest.raises(ConfigError, match="hand script.segment_s"):
        HandScript([[0.4, 0.0, 0.3]], segment_s=0.0)
    with pytest.raises(ConfigError, match="at most 12"):
        HandScript(((0.4, 0.0, 0.3),), max_tau=20.0)


class Robot:
    """Echoes the last command as tau_J_d, as libfranka's state does; never moves."""

    name = "fake"
    echoes_commands = True
    robot_time = 4.0

    def __init__(self, model):
        self.model = model
        self.t = 0.0
        self.last = np.zeros(7)

    def read(self):
        self.t += 0.001
        x, r = self.model.ee_pose(Q)
        return ArmState(self.t, Q.copy(), np.zeros(7), np.zeros(7), self.last.copy(), x, r)

    def write(self, tau):
        self.last = np.array(tau)


def test_the_hand_pulls_once_armed_within_its_bounds_and_hides_from_the_echo():
    model = ArmModel()
    robot = Robot(model)
    x0 = model.ee_pose(Q)[0]
    hand = ScriptedHandDriver(robot, HandScript((tuple(x0 + [0.0, 0.0, 0.05]),), 1.0))
    assert hand.robot_time == 4.0 and hand.echoes_commands  # passed through
    trial = [TrialState.IDLE]
    hand.view = LoopView(lambda: trial[0], lambda: True)
    loop_tau = np.full(7, 0.3)
    for _ in range(20):  # not armed: no hand
        state = hand.read()
        hand.write(loop_tau)
    assert np.allclose(robot.last, loop_tau)
    trial[0] = TrialState.ARMED
    for _ in range(1000):
        state = hand.read()
        np.testing.assert_allclose(state.tau_J_d, loop_tau, atol=1e-12)  # the loop's own
        hand.write(loop_tau)
        added = robot.last - loop_tau
        assert np.all(np.abs(added) <= 10.0 + 1e-12)
    # After 1 s the target is 5 cm above the start; the arm has not moved, so the hand
    # pulls upwards: J^T f with f ≈ 600 N/m · 0.05 m = 30 N along +z (within the clamp).
    jac = model.jacobian(Q)
    f = np.linalg.lstsq(jac.T, np.clip(added, -10, 10), rcond=None)[0]
    assert f[2] > 5.0 and abs(f[0]) < f[2] and abs(f[1]) < f[2]
    hand.view.coupled = lambda: False  # a latched stop: it lets go at its slew
    previous = added.copy()
    for _ in range(5):
        hand.read()
        hand.write(loop_tau)
        now = robot.last - loop_tau
        assert np.all(np.abs(now - previous) <= 0.2 + 1e-12)
        previous = now
    for _ in range(100):
        hand.read()
        hand.write(loop_tau)
    np.testing.assert_allclose(robot.last, loop_tau, atol=1e-12)


class LateRobot(Robot):
    """Echoes the command before the last one, as when each command arrives a state late."""

    def __init__(self, model):
        super().__init__(model)
        self.before = np.zeros(7)

    def read(self):
        state = super().read()
        return ArmState(
            state.time,
            state.q,
            state.dq,
            state.tau_J,
            self.before.copy(),
            state.ee_position,
            state.ee_rotation,
        )

    def write(self, tau):
        self.before = self.last
        super().write(tau)


def test_a_command_that_arrives_a_state_late_shows_the_loops_command_before():
    model = ArmModel()
    robot = LateRobot(model)
    x0 = model.ee_pose(Q)[0]
    hand = ScriptedHandDriver(robot, HandScript((tuple(x0 + [0.0, 0.0, 0.05]),), 1.0))
    hand.view = LoopView(lambda: TrialState.ARMED, lambda: True)
    sent = []
    for k in range(300):  # the hand's torque changes every tick while it builds up
        state = hand.read()
        if len(sent) >= 2:  # the echo is the loop's command before the last one
            np.testing.assert_allclose(state.tau_J_d, sent[-2], atol=1e-9)
        loop_tau = np.full(7, 0.01 * k)
        hand.write(loop_tau)
        sent.append(loop_tau)
    assert np.any(np.abs(robot.last - sent[-1]) > 0.5)  # the hand does push


def test_after_a_trial_the_way_back_ends_at_home_when_the_script_names_one():
    model = ArmModel()
    x0 = model.ee_pose(Q)[0]
    up = tuple(x0 + [0.0, 0.0, 0.05])
    home = tuple(x0 - [0.0, 0.0, 0.02])
    targets = {}
    for name, script in (
        ("start", HandScript((up,), 0.1)),
        ("home", HandScript((up,), 0.1, home=home)),
    ):
        robot = Robot(model)  # never moves: the hand's target is what its path says
        hand = ScriptedHandDriver(robot, script)
        trial = [TrialState.ARMED]
        hand.view = LoopView(lambda t=trial: t[0], lambda: True)
        for _ in range(200):  # 0.2 s: at the waypoint
            hand.read()
            hand.write(np.zeros(7))
        trial[0] = TrialState.COMPLETED  # ended: back
        for _ in range(300):
            hand.read()
            hand.write(np.zeros(7))
        targets[name] = hand._target.copy()
    np.testing.assert_allclose(targets["start"], x0, atol=1e-9)  # where its path began
    np.testing.assert_allclose(targets["home"], home, atol=1e-9)
    with pytest.raises(ConfigError, match="home"):
        HandScript((up,), home=(0.0, float("nan"), 0.0))
