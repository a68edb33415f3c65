"""The master cap: joint torque and handle force bounds, at and just past each bound."""

import numpy as np
import pytest

from haptwin.control.arm.master_side import MasterSide
from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.laws.master_cap import MasterCap, cap_master_torque, handle_force
from haptwin.control.link.packets import SlavePacket
from haptwin.control.model import ArmModel
from haptwin.errors import ConfigError
from tests.control.test_sides import DT, Q0, state

#: A Jacobian whose first six joints move the handle along/about one base axis each:
#: then w = τ[:6], so the handle force is τ[:3] (hand-computable).
J_AXES = np.hstack([np.eye(6), np.zeros((6, 1))])
CAP = np.array([20.0, 20.0, 20.0, 20.0, 5.0, 5.0, 5.0])


def tau(*values):
    return np.array(values + (0.0,) * (7 - len(values)))


def test_a_torque_at_its_joint_bound_passes_and_just_past_it_scales_to_it():
    at = tau(0, 0, 0, 20.0)  # joint 4 moves no handle force in J_AXES
    out, scale = cap_master_torque(at, J_AXES, CAP, 40.0)
    assert scale == 1.0 and out is at
    past = tau(0, 0, 0, 25.0, 2.0)
    out, scale = cap_master_torque(past, J_AXES, CAP, 40.0)
    assert scale == pytest.approx(0.8)
    assert out == pytest.approx(tau(0, 0, 0, 20.0, 1.6))  # direction kept


def test_a_handle_force_at_its_bound_passes_and_past_it_scales_to_it():
    at = tau(12.0, 16.0)  # |f| = 20 N
    assert np.linalg.norm(handle_force(at, J_AXES)) == pytest.approx(20.0, rel=1e-8)  # λ² = 1e-9
    out, scale = cap_master_torque(at, J_AXES, CAP, 20.0)
    assert scale == 1.0
    out, scale = cap_master_torque(at, J_AXES, CAP, 10.0)
    assert scale == pytest.approx(0.5) and out == pytest.approx(tau(6.0, 8.0))


def test_the_tighter_of_the_two_bounds_wins():
    # joint 1 at 30 N·m needs s = 2/3; the force (30, 0, 0) N at 40 N would need none
    out, scale = cap_master_torque(tau(30.0), J_AXES, CAP, 40.0)
    assert scale == pytest.approx(2 / 3) and out[0] == pytest.approx(20.0)
    # the same torque under a 10 N force bound: s = 1/3
    out, scale = cap_master_torque(tau(30.0), J_AXES, CAP, 10.0)
    assert scale == pytest.approx(1 / 3) and out[0] == pytest.approx(10.0)


def test_the_real_arm_pushing_80_newtons_down_renders_40():
    model = ArmModel()
    jacobian = model.jacobian(Q0)
    f = np.array([0.0, 0.0, -80.0])
    pushing = jacobian.T @ np.concatenate([f, np.zeros(3)])
    assert handle_force(pushing, jacobian) == pytest.approx(f, rel=1e-6, abs=1e-6)
    big = np.full(7, 1e3)  # joint bound out of the way
    out, scale = cap_master_torque(pushing, jacobian, big, 40.0)
    assert scale == pytest.approx(0.5)
    assert np.linalg.norm(handle_force(out, jacobian)) == pytest.approx(40.0, rel=1e-6)


def test_bad_input_passes_to_the_safety_stage_or_renders_nothing():
    nan = tau(float("nan"))
    out, scale = cap_master_torque(nan, J_AXES, CAP, 40.0)
    assert scale == 1.0 and np.isnan(out[0])  # for the safety stage to latch non_finite
    broken = np.full((6, 7), np.nan)
    out, scale = cap_master_torque(tau(1.0), broken, CAP, 40.0)
    assert scale == 0.0 and not out.any()
    zero, scale = cap_master_torque(np.zeros(7), J_AXES, CAP, 40.0)
    assert scale == 1.0 and not zero.any()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"tau_max": (20.0,) * 6}, "master_cap.tau_max"),
        ({"tau_max": (20.0,) * 6 + (0.0,)}, "master_cap.tau_max"),
        ({"force_max": 0.0}, "master_cap.force_max"),
        ({"force_max": float("inf")}, "master_cap.force_max"),
    ],
)
def test_a_bad_cap_is_refused_by_name(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        MasterCap(**kwargs)


def test_the_master_side_caps_a_torque_coupling_spike_and_says_so():
    model = ArmModel(tool_offset=0.09)
    side = MasterSide(model, CouplingConfig(condition=Condition.TORQUE), DT)
    spike = np.array([60.0, 60.0, 60.0, 60.0, 10.0, 10.0, 10.0])  # the slave hit something
    out = None
    for k in range(300):
        t = k * DT
        packet = SlavePacket(t, Q0, np.zeros(7), spike, model.ee_pose(Q0)[0])
        out = side.step(state(model, Q0, t=t), packet, t)
    assert out.cap_scale < 1.0
    cap = MasterCap()
    assert np.all(np.abs(out.tau) <= np.asarray(cap.tau_max) + 1e-9)
    assert np.linalg.norm(handle_force(out.tau, model.jacobian(Q0))) <= cap.force_max + 1e-6
    assert np.any(np.abs(out.mixed) > np.asarray(cap.tau_max))  # it did bite
    quiet = MasterSide(model, CouplingConfig(condition=Condition.TORQUE), DT)
    small = SlavePacket(0.0, Q0, np.zeros(7), np.full(7, 0.5), model.ee_pose(Q0)[0])
    assert quiet.step(state(model, Q0), small, 0.0).cap_scale == 1.0
