import dataclasses

import numpy as np

from haptwin.control.arm_state import ArmMode, ArmState
from haptwin.control.arm_watch import ArmWatch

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
