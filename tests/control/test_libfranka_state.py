"""The drivers' conversions and checks that need no robot."""

import importlib.util

import numpy as np
import pytest

from haptwin.control.arm.arm_state import ArmMode
from haptwin.control.drivers.errors import DriverError, connect_message
from haptwin.control.drivers.factory import make_driver
from haptwin.control.drivers.libfranka_state import error_names, mode_of
from haptwin.control.drivers.load import flange_load
from haptwin.control.drivers.robot_gravity import ReportedGravity, gravity_agrees
from haptwin.control.lab_config import ArmSpec
from haptwin.control.model import ArmModel
from haptwin.control.payload import Payload


class FakeErrors:
    """As libfranka's ``Errors``: one bool attribute per error, truthy when any is set."""

    def __init__(self, **set_):
        self.joint_reflex = set_.get("joint_reflex", False)
        self.power_limit_violation = set_.get("power_limit_violation", False)

    def __bool__(self):
        return self.joint_reflex or self.power_limit_violation


class FakeMode:
    def __init__(self, name):
        self.name = name


def test_errors_and_modes_take_libfranka_names():
    assert error_names(FakeErrors()) == ()
    assert error_names(FakeErrors(joint_reflex=True)) == ("joint_reflex",)
    assert mode_of(FakeMode("Move")) is ArmMode.MOVE
    assert mode_of(FakeMode("UserStopped")) is ArmMode.USER_STOPPED
    assert mode_of(FakeMode("Nonsense")) is ArmMode.OTHER


def test_panda_python_mode_names_map_as_pylibfranka_names_do():
    from tests.control.fake_panda_py import RobotMode

    expected = {
        "kMove": ArmMode.MOVE,
        "kIdle": ArmMode.IDLE,
        "kReflex": ArmMode.REFLEX,
        "kGuiding": ArmMode.GUIDING,
        "kUserStopped": ArmMode.USER_STOPPED,
        "kAutomaticErrorRecovery": ArmMode.RECOVERY,
        "kOther": ArmMode.OTHER,
    }
    assert {m.name: mode_of(m) for m in RobotMode} == expected
    assert mode_of(FakeMode("Move")) is mode_of(RobotMode.kMove)


def test_the_payload_moves_from_the_tcp_to_the_flange_frame():
    peg = Payload(0.1, (0.0, 0.0, 0.02), ((1e-4, 0, 0), (0, 2e-4, 0), (0, 0, 3e-5)))
    mass, com, inertia = flange_load(peg)
    assert mass == 0.1 and np.allclose(com, [0, 0, 0.1234])
    inertia = np.reshape(inertia, (3, 3), order="F")
    assert np.allclose(np.linalg.eigvalsh(inertia), sorted([1e-4, 2e-4, 3e-5]))
    assert inertia[2, 2] == pytest.approx(3e-5)  # the rotation is about z


def test_reported_gravity_answers_the_robot_s_only_when_trusted_and_for_the_same_state():
    model = ArmModel()
    q = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    ours = model.gravity(q)
    assert gravity_agrees(ours + 0.5, ours) == (True, pytest.approx(0.5))
    plausible, diff = gravity_agrees(np.zeros(7), ours)  # what franky-sim's model answers
    assert not plausible and diff > 6
    reported = ReportedGravity(model)
    reported.update(q, ours + 0.5)
    assert np.allclose(reported.gravity(q), ours)  # not trusted: ours
    reported.use_robot = True
    assert np.allclose(reported.gravity(q), ours + 0.5)  # trusted, same state: the robot's
    assert np.allclose(reported.gravity(q.copy()), ours)  # another q: ours
    assert reported.jacobian(q).shape == (6, 7)


def test_a_version_mismatch_says_which_library_each_robot_needs():
    message = connect_message(
        "slave", "fr3", "10.0.0.2", RuntimeError("Incompatible library version")
    )
    assert 'robot = "panda"' in message and "0.9.2" in message
    # what panda-python's libfranka 0.9.2 says to franky-sim's newer protocol
    message = connect_message("slave", "panda", "127.0.0.1", RuntimeError("incorrect object size"))
    assert 'robot = "fr3"' in message


@pytest.mark.skipif(importlib.util.find_spec("panda_py") is not None, reason="panda-python here")
def test_a_missing_driver_library_names_the_extra():
    with pytest.raises(DriverError, match=r"\.\[panda\]"):
        make_driver("slave", ArmSpec("panda", "10.0.0.2"), ArmModel())


class LoadState:
    def __init__(self, m_ee=0.73, com=(-0.01, 0.0, 0.03), m_load=0.0):
        self.m_ee, self.F_x_Cee, self.m_load = m_ee, com, m_load


def test_the_robots_load_must_be_haptwins_and_a_mismatch_is_named():
    from haptwin.control.drivers.load_check import load_mismatch, mismatch_message

    assert load_mismatch(LoadState(), 0.0) == []  # Desk's Franka Hand (franky-sim's too)
    assert load_mismatch(LoadState(m_ee=0.76, m_load=0.1), 0.1) == []  # fingers, the peg
    no_hand = load_mismatch(LoadState(m_ee=0.0, com=(0.0, 0.0, 0.0)), 0.0)
    assert len(no_hand) == 2 and no_hand[0].startswith("m_ee: robot 0.000 kg, haptwin 0.730")
    assert "no Franka Hand set in Desk" in no_hand[0] and no_hand[1].startswith("F_x_Cee")
    load = load_mismatch(LoadState(m_load=0.0), 0.1)
    assert load == ["m_load: robot 0.000 kg, haptwin 0.100 kg"]
    assert "Settings → End effector" in mismatch_message("slave", load)


def test_a_panda_whose_desk_has_no_hand_refuses_to_start(monkeypatch):
    from haptwin.control.drivers.panda import PandaDriver
    from haptwin.control.lab_config import CollisionConfig
    from tests.control import fake_panda_py

    fake_panda_py.install(monkeypatch)
    robot = fake_panda_py.FakeRobot()
    robot.m_ee = 0.0  # the fake's states carry it from here
    monkeypatch.setattr(fake_panda_py.Panda, "next_robot", robot)
    monkeypatch.setattr(fake_panda_py.RobotState, "m_ee", 0.0, raising=False)
    driver = PandaDriver("master", "10.0.0.2", ArmModel())
    with pytest.raises(DriverError, match="m_ee: robot 0.000 kg"):
        driver.configure(CollisionConfig(), None)
