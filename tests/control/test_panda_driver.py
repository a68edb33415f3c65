"""The Panda driver against a fake with panda-python's names and behaviour (fake_panda_py)."""

import re

import numpy as np
import pytest

from haptwin.control.arm.arm_state import ArmMode
from haptwin.control.arm.arm_watch import ArmWatch
from haptwin.control.drivers.errors import DriverError
from haptwin.control.model import ArmModel
from tests.control import fake_panda_py as fake

#: Generous waits: the tests must not depend on this machine's scheduling.
WAIT_S = 10.0


@pytest.fixture
def robot(monkeypatch):
    fake.install(monkeypatch)
    robot = fake.FakeRobot()
    monkeypatch.setattr(fake.Panda, "next_robot", robot)
    return robot


def make_driver(**kwargs):
    from haptwin.control.drivers.panda import PandaDriver

    kwargs.setdefault("tick_timeout_s", WAIT_S)
    kwargs.setdefault("state_wait_s", WAIT_S)
    kwargs.setdefault("allow_no_rt", True)  # pytest does not run at SCHED_FIFO
    return PandaDriver("slave", "10.0.0.2", ArmModel(), **kwargs)


def ticks(driver, torques):
    """Run one tick per torque (read, then write); the states read."""
    states = []
    for tau in torques:
        states.append(driver.read())
        driver.write(np.asarray(tau, dtype=float))
    return states


def test_each_tick_answers_one_libfranka_callback_unfiltered_and_unlimited(robot):
    driver = make_driver()
    assert driver.first_state().mode is ArmMode.IDLE  # panda-python's "kIdle"
    driver.start()
    assert robot.control_calls == []  # control begins at the first read, not at start
    sent = [np.full(7, 0.1 * k) for k in range(1, 6)]
    states = ticks(driver, sent)
    driver.stop()
    assert robot.control_calls == [(False, 1000.0)]
    assert all(s.mode is ArmMode.MOVE and s.ok for s in states)
    # each callback returned that tick's torque, in order, and the last one finished
    received = [t.tau_J for t in robot.received]
    assert np.allclose(received[:5], sent)
    assert robot.received[-1].motion_finished and np.allclose(received[-1], sent[-1])
    # the robot reports the previous tick's command as tau_J_d
    assert np.allclose(states[1].tau_J_d, sent[0]) and np.allclose(states[4].tau_J_d, sent[3])
    assert robot.mode is fake.RobotMode.kIdle


def test_a_reflex_is_a_fault_with_libfranka_words_and_recover_resumes(robot):
    driver = make_driver()
    driver.start()
    robot.reflex_after = 3
    watch = ArmWatch(0.8, 50)
    before = ticks(driver, [np.zeros(7)] * 3)
    assert not any(watch.check(s) for s in before)
    reflex_time = driver.robot_time
    after = ticks(driver, [np.ones(7)] * 2)  # outside control now: commands are ignored
    assert all(s.mode is ArmMode.REFLEX and "joint_reflex" in s.errors for s in after)
    assert watch.check(after[0]) and "joint_reflex" in watch.reason
    assert "reflex" in driver.control_error
    assert len(robot.received) == 3  # nothing more was sent
    # the driver reads the robot, not panda-python's cached state: time and pose move on
    cached = driver._panda.get_state()
    assert after[1].q[0] > after[0].q[0] > cached.q[0]
    assert driver.robot_time > reflex_time
    driver.recover()
    assert robot.recoveries == 1 and not robot.errors
    resumed = ticks(driver, [np.zeros(7)] * 2)
    driver.stop()
    assert all(s.mode is ArmMode.MOVE and s.ok for s in resumed)
    assert len(robot.control_calls) == 2


def test_a_tick_that_does_not_answer_ends_control_and_the_robot_stops(robot):
    driver = make_driver(tick_timeout_s=0.05)
    driver.start()
    driver.read()  # no write: the process stalled
    state = driver.read()
    assert "no torque within 50 ms" in driver.control_error
    assert robot.mode is fake.RobotMode.kIdle and robot.received == []
    watch = ArmWatch(0.8, 50)
    assert watch.check(state)  # mode idle (libfranka cancelled the motion)
    assert state.mode is ArmMode.IDLE


def test_a_lost_link_stops_the_state_clock_which_is_a_fault(robot):
    from haptwin.control.drivers.libfranka_state import CLOCK_STOPPED

    driver = make_driver()
    driver.start()
    ticks(driver, [np.zeros(7)] * 2)
    robot.unplugged = True
    # the robot's next state may already be with the callback: one tick more
    states = ticks(driver, [np.zeros(7)] * 3)[1:]
    assert all(CLOCK_STOPPED in s.errors for s in states)
    assert "Timeout" in driver.control_error
    watch = ArmWatch(0.8, 50)
    assert watch.check(states[-1]) and CLOCK_STOPPED in watch.reason
    driver.stop()  # nothing left to stop; does not raise


def test_an_error_left_by_panda_python_refuses_the_start(robot):
    driver = make_driver()
    driver._panda.pending_error = fake.ControlException("libfranka: motion aborted by reflex!")
    with pytest.raises(DriverError, match="slave: torque control did not start: .*reflex"):
        driver.start()
    assert robot.control_calls == []


def test_the_robot_model_s_coriolis_torque_is_added_and_tau_J_d_reads_as_haptwin_s(robot):
    driver = make_driver()
    driver._robot_model = driver._panda.get_model()  # as configure loads it
    driver.model.use_robot = True  # its gravity agreed with ours
    driver.start()
    sent = [np.full(7, 0.1 * k) for k in range(1, 6)]
    states = ticks(driver, sent)
    driver.stop()
    # the fake's c = 2 q̇² at q̇ = 0.1 rad/s: 0.02 N·m on every joint, on every command
    received = np.array([t.tau_J for t in robot.received[:5]])
    np.testing.assert_allclose(received, np.array(sent) + 0.02)
    # tau_J_d is what the robot received less what the driver added: haptwin's own
    np.testing.assert_allclose(states[1].tau_J_d, sent[0])
    np.testing.assert_allclose(states[4].tau_J_d, sent[3])
    assert driver.info()["coriolis"] == "robot"


def test_a_robot_model_whose_gravity_was_not_trusted_adds_no_coriolis(robot):
    driver = make_driver()
    driver._robot_model = driver._panda.get_model()
    assert not driver.model.use_robot  # a simulator answering g = 0, say
    driver.start()
    sent = [np.full(7, 0.1 * k) for k in range(1, 4)]
    ticks(driver, sent)
    driver.stop()
    np.testing.assert_allclose([t.tau_J for t in robot.received[:3]], sent)
    assert driver.info()["coriolis"] == "none"


def test_each_torque_is_taken_by_libfranka_s_callback_before_write_returns(robot):
    driver = make_driver()
    driver.start()
    for k in range(1, 6):
        driver.read()
        driver.write(np.full(7, 0.1 * k))
        # torque first: the callback has answered before the tick's post-write work
        assert driver._loop.answered == k
        assert np.allclose(driver._loop._last_tau, 0.1 * k)
    driver.stop()


def test_a_state_that_stops_arriving_latches_within_5_ms_of_robot_time(robot):
    from haptwin.control.drivers.panda import STATE_WAIT_S

    assert STATE_WAIT_S == 0.005  # the default wait for the next state
    driver = make_driver(state_wait_s=STATE_WAIT_S)
    robot.silent_after = 3  # libfranka waits for the robot with the GIL released
    driver.start()
    watch = ArmWatch(0.8, 50)
    assert not any(watch.check(s) for s in ticks(driver, [np.zeros(7)] * 3))
    last = driver.robot_time
    state = driver.read()  # no state came within 5 ms: control ends, the fault shows
    assert "no state from the robot for 5 ms" in driver.control_error
    assert watch.check(state)  # latched at the first read after the states stopped,
    assert driver.robot_time - last <= 0.005  # within 5 ms of robot time
    robot.resume.set()
    driver.stop()


def test_a_state_late_while_the_library_holds_the_gil_latches_with_its_robot_time(robot):
    from haptwin.control.drivers.panda import STATE_LATE

    driver = make_driver(state_wait_s=0.005)
    robot.silent_after, robot.silence_ms, robot.silence_holds_gil = 2, 30, True
    driver.start()
    watch = ArmWatch(0.8, 50)
    assert not any(watch.check(s) for s in ticks(driver, [np.zeros(7)] * 2))
    state = driver.read()  # the first moment Python runs again, 30 ms of robot time later
    assert watch.check(state)  # latched at that first read, however it came
    if STATE_LATE in state.errors:  # the late state arrived: its lateness is named
        assert re.search(r"3\d ms of robot time after the last", driver.control_error)
    else:  # the 5 ms wait ran out first
        assert "no state from the robot for 5 ms" in driver.control_error
    driver.stop()
