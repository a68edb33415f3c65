import dataclasses

import numpy as np

from haptwin.control.arm.arm_state import ArmMode, ArmState
from haptwin.control.arm.arm_watch import ArmWatch

OK = ArmState(0.0, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(3), np.eye(3))


def test_errors_and_a_mode_other_than_move_are_faults():
    watch = ArmWatch(0.8, 50)
    assert not watch.check(OK)
    assert watch.check(dataclasses.replace(OK, errors=("joint_reflex",)))
    assert "joint_reflex" in watch.reason
    assert watch.check(dataclasses.replace(OK, mode=ArmMode.USER_STOPPED))
    assert "user_stopped" in watch.reason


def test_a_low_success_rate_is_a_fault_only_when_sustained():
    watch = ArmWatch(0.8, 50)
    low = dataclasses.replace(OK, command_success_rate=0.5)
    assert not any(watch.check(low) for _ in range(49))
    assert not watch.check(OK)  # one good tick starts the count again
    assert not any(watch.check(low) for _ in range(49))
    assert watch.check(low) and "success rate 0.50" in watch.reason
    assert watch.lowest_success_rate == 0.5
    watch.reset()
    assert watch.lowest_success_rate == 1.0 and not watch.check(OK)


def test_a_command_counts_as_received_when_tau_J_d_echoes_it_in_single_precision():
    watch = ArmWatch(0.8, 50)
    sent = np.array([86.9, -12.0, 0.123456789, 0, 0, 0, 3.3])
    echoed = dataclasses.replace(OK, tau_J_d=sent.astype(np.float32).astype(float))
    assert not any(watch.check(echoed, sent) for _ in range(100))
    assert watch.lost == 0 and watch.unconfirmed_s == 0.0


def test_commands_not_echoed_for_15_robot_ms_are_a_fault_and_one_echo_starts_again():
    watch = ArmWatch(0.8, 50)
    sent = np.full(7, 1.0)
    behind = dataclasses.replace(OK, tau_J_d=np.full(7, 0.999))  # the one before
    assert not any(watch.check(behind, sent) for _ in range(14))  # 14 ms
    assert not watch.check(dataclasses.replace(OK, tau_J_d=sent), sent)  # it arrived
    assert not any(watch.check(behind, sent, elapsed=0.004) for _ in range(3))  # 12 ms
    assert watch.check(behind, sent, elapsed=0.004)  # 16 ms of the robot's clock
    assert "no new command of haptwin's for 16 ms" in watch.reason and watch.lost == 18
    watch.reset()
    assert watch.unconfirmed_s == 0.0 and not watch.check(behind, None)  # nothing sent yet


def test_commands_arriving_one_state_late_count_as_received_a_stalled_one_does_not():
    watch = ArmWatch(0.8, 50)
    commands = [np.full(7, 0.01 * k) for k in range(60)]
    # every state shows the command before the last one: each arrived, a tick late
    for k in range(2, 60):
        late = dataclasses.replace(OK, tau_J_d=commands[k - 2])
        assert not watch.check(late, commands[k - 1])
    assert watch.unconfirmed_s == 0.0
    # the process stalled between a read and its write: the robot keeps showing the
    # same old command while the clock runs on
    watch.reset()
    watch.check(dataclasses.replace(OK, tau_J_d=commands[0]), commands[0])
    stalled = dataclasses.replace(OK, tau_J_d=commands[0])
    assert watch.check(stalled, commands[1], elapsed=0.016)
    assert "no new command of haptwin's for 16 ms" in watch.reason
