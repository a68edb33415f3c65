import numpy as np
import pytest

from haptwin.control.arm.ik import IKDidNotConverge, solve_ik
from haptwin.control.arm.neutral import READY_Q
from haptwin.control.model import ArmModel


def test_reaches_a_pose_in_front_of_the_arm():
    model = ArmModel(tool_offset=0.09)
    _, rotation = model.ee_pose(READY_Q)
    target = np.array([0.5, 0.2, 0.1])
    q = solve_ik(model, target, rotation, READY_Q)
    p, r = model.ee_pose(q)
    np.testing.assert_allclose(p, target, atol=1e-4)
    np.testing.assert_allclose(r, rotation, atol=1e-4)
    assert np.all(q >= model.q_lower) and np.all(q <= model.q_upper)


def test_an_unreachable_target_raises_with_the_best_effort():
    model = ArmModel()
    with pytest.raises(IKDidNotConverge) as info:
        solve_ik(model, np.array([2.0, 0.0, 0.5]), np.eye(3), READY_Q, max_iters=50)
    assert info.value.q.shape == (7,)
    assert info.value.error > 0.1
