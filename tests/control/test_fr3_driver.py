"""The FR3 driver against a fake pylibfranka (fake_pylibfranka): start, stop, reflex, RT."""

import numpy as np
import pytest

from haptwin.control.arm.arm_state import ArmMode
from haptwin.control.drivers.errors import DriverError
from haptwin.control.model import ArmModel
from tests.control import fake_pylibfranka as fake


@pytest.fixture
def robot(monkeypatch):
    fake.install(monkeypatch)
    return fake.Scripted


def make_driver(allow_no_rt: bool = True):
    """The FR3 driver; without real-time enforcement unless asked, since pytest does not
    run at SCHED_FIFO."""
    from haptwin.control.drivers.fr3 import Fr3Driver

    return Fr3Driver("master", "172.16.0.2", ArmModel(), allow_no_rt=allow_no_rt)


def test_control_starts_at_the_first_read_and_ends_with_motion_finished(robot, monkeypatch):
    import os

    driver = make_driver(allow_no_rt=False)
    assert robot.realtime_config is fake.RealtimeConfig.kEnforce
    assert driver.info()["realtime"] == "enforced"
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: os.SCHED_FIFO)  # as arm_realtime
    driver.start()
    assert robot.controls_started == 0  # set-up after start() costs the robot nothing
    for k in range(3):
        state = driver.read()
        assert state.mode is ArmMode.MOVE and driver.elapsed == 0.001
        driver.write(np.full(7, 0.5 * (k + 1)))
    driver.stop()
    last = robot.received[-1]
    assert last.motion_finished and last.tau_J == [1.5] * 7  # the last torque, finished
    assert robot.stop_moves_from_destructor == 0 and robot.mode is fake.RobotMode.Idle
    import gc

    gc.collect()
    assert robot.stop_moves_from_destructor == 0


def test_a_stop_after_a_reflex_sends_nothing_and_does_not_raise(robot):
    driver = make_driver()
    driver.start()
    robot.reflex_after = 2
    for _ in range(2):
        driver.read()
        driver.write(np.zeros(7))
    state = driver.read()  # the reflex ends libfranka's control
    assert "joint_reflex" in state.errors and "reflex" in driver.control_error
    sent = len(robot.received)
    driver.write(np.ones(7))  # ignored
    driver.stop()
    import gc

    gc.collect()
    assert len(robot.received) == sent and robot.stop_moves_from_destructor == 0
    driver.recover()
    assert robot.recoveries == 1 and driver.read().mode is ArmMode.MOVE
    driver.stop()
    assert robot.received[-1].motion_finished


def test_without_a_real_time_kernel_the_connection_says_how_to_fix_it(robot):
    robot.realtime_kernel = False
    with pytest.raises(DriverError, match="PREEMPT_RT.*haptwin doctor --config") as err:
        make_driver(allow_no_rt=False)
    assert "--allow-no-rt" in str(err.value)


def test_enforced_real_time_refuses_torque_control_outside_sched_fifo(robot, monkeypatch):
    import os

    driver = make_driver(allow_no_rt=False)
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: os.SCHED_OTHER)
    with pytest.raises(DriverError, match="does not run at SCHED_FIFO"):
        driver.start()
    driver.read()  # nothing was armed: no torque control began
    assert robot.controls_started == 0


def test_allow_no_rt_connects_without_real_time_and_says_so_loudly(robot, capsys):
    robot.realtime_kernel = False
    driver = make_driver(allow_no_rt=True)
    assert robot.realtime_config is fake.RealtimeConfig.kIgnore
    assert "NOT enforced" in driver.info()["realtime"]
    assert "NOT enforced" in capsys.readouterr().err


def test_a_lost_link_outside_control_gives_the_last_state_with_its_clock_stopped(
    robot, monkeypatch
):
    from haptwin.control.arm.arm_watch import ArmWatch
    from haptwin.control.drivers.libfranka_state import CLOCK_STOPPED

    driver = make_driver()
    before = driver.first_state()

    def gone():
        raise RuntimeError("Net Exception")

    monkeypatch.setattr(driver._robot, "read_once", gone)
    state = driver.read()  # no exception out of the arm's loop
    assert CLOCK_STOPPED in state.errors and np.allclose(state.q, before.q)
    assert "Net Exception" in driver.control_error
    watch = ArmWatch(0.8, 50)
    assert watch.check(state) and CLOCK_STOPPED in watch.reason


def test_coriolis_is_added_within_the_rate_limit_of_what_the_robot_received(robot):
    from haptwin.control.arm.arm_watch import ArmWatch

    driver = make_driver()
    driver._robot_model = driver._robot.load_model()  # as configure loads it
    driver.model.use_robot = True  # its gravity agreed with ours
    robot.dq = [0.5, -0.5, 0.2, 0.0, 1.0, 0.0, 0.1]  # c = 2 q̇²: 0.5, 0.5, 0.08, 0, 2, 0, 0.02
    driver.start()
    watch = ArmWatch(0.8, 50)
    ours = [np.full(7, 0.5 * k) for k in range(4)]  # 0, 0.5, 1, 1.5 N·m
    totals = []
    for k, tau in enumerate(ours):
        state = driver.read()
        if k:  # tau_J_d reads as haptwin's last command, not the total: it arrived
            np.testing.assert_allclose(state.tau_J_d, ours[k - 1])
            assert not watch.check(state, ours[k - 1])
        driver.write(tau)
        totals.append(robot.received[-1].tau_J)
    driver.stop()
    totals = np.array(totals)
    # joint 1: c = 0.5 added in full; joint 5: c = 2 would step by 2 N·m at once, so the
    # total ramps at 0.999999 N·m per tick from what the robot received until it is 1.5 + 2
    np.testing.assert_allclose(totals[:, 0], [0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(totals[:, 4], [0.999999, 1.999998, 2.999997, 3.5])
    np.testing.assert_allclose(totals[:, 3], [0.0, 0.5, 1.0, 1.5])  # c = 0
    assert driver.info()["coriolis"] == "robot"


def test_the_filter_is_calibrated_from_the_sensor_at_rest_and_refused_when_the_arm_moves(robot):
    from haptwin.control.arm.startup import calibrate_at_rest
    from haptwin.errors import ConfigError

    driver = make_driver()
    robot.noise_std = 0.05  # N·m of white noise on every joint
    noise = calibrate_at_rest(driver)
    # R is the sensor's variance, 0.0025 (N·m)², within the spread of 500 samples
    np.testing.assert_allclose(noise.measurement, 0.05**2, rtol=0.2)
    # Q gives the filter its 20 Hz natural frequency: s = R dt (2π 20)⁴
    expected_q = np.array(noise.measurement) * 0.001 * (2 * np.pi * 20) ** 4
    np.testing.assert_allclose(noise.process, expected_q, rtol=1e-9)
    assert robot.controls_started == 0  # all before torque control
    robot.dq = [0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(ConfigError, match="joint 3 moved at 0.050 rad/s"):
        calibrate_at_rest(driver)


def test_gravity_disagreement_of_1_nm_refuses_start_up_naming_the_joint(robot):
    from haptwin.control.lab_config import CollisionConfig

    driver = make_driver()
    ours = driver.model._model.gravity
    robot.q = [0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785]
    robot.gravity = lambda q: ours(q) + np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    expected = ours(np.array(robot.q))[2]
    with pytest.raises(DriverError, match="joint 3") as err:
        driver.configure(CollisionConfig(), None)
    assert f"robot {expected + 1.0:.3f} N·m, haptwin {expected:.3f} N·m" in str(err.value)
    assert 'gravity = "robot"' in str(err.value)  # and how to name the model instead
    assert not driver.model.use_robot and robot.controls_started == 0
    # 0.4 N·m apart is the same robot: its gravity is used
    robot.gravity = lambda q: ours(q) + 0.4
    assert driver.configure(CollisionConfig(), None) == pytest.approx(0.4)
    assert driver.model.use_robot
    # the lab file names the model: used without the check, the difference still reported
    robot.gravity = None  # all zeros, as franky-sim's
    assert driver.configure(CollisionConfig(), None, gravity="haptwin") > 1.0
    assert not driver.model.use_robot and driver.info()["gravity"] == "haptwin"


def test_reflex_in_destructor_path_never_reached_and_the_control_lock_is_freed(robot):
    """libfranka's ``~ActiveControl`` runs ``cancelMotion`` for an unfinished control, and
    for a motion a reflex aborted that throws in the destructor (the process terminates).
    The driver finishes every control it lets go, so recovery finds the lock free."""
    import gc

    driver = make_driver()
    driver.start()
    robot.reflex_after = 3
    for _ in range(3):
        driver.read()
        driver.write(np.zeros(7))
    state = driver.read()  # readOnce raises: the control is aborted, not finished
    gc.collect()
    assert robot.terminations == 0 and robot.locked == 0
    assert "joint_reflex" in state.errors
    assert "motion aborted by reflex" in driver.control_error  # libfranka's own words
    driver.stop()  # nothing left to end, nothing raised
    driver.recover()  # automaticErrorRecovery needs the control lock: it is free
    assert robot.recoveries == 1 and driver.read().mode is ArmMode.MOVE
    # a stop whose last read meets a reflex finishes the dead control as well
    robot.reflex_after = 0
    driver.stop()
    gc.collect()
    assert robot.terminations == 0 and robot.locked == 0
    assert robot.controls_started == 2
