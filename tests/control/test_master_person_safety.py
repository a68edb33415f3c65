"""The master with a person's hand on it: capped in every phase, its start-up move slow
and paused by a push. A simulated arm (``sim.driver.SimulatedFranka``) stands in for
the robot under the arm loop, and the hand is a spring on the handle."""

import numpy as np
import pytest

from haptwin.control.arm.arm_loop import ArmLoop
from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, Motion, Phase
from haptwin.control.lab_config import (
    MASTER_HANDLE_SPEED_MAX,
    MASTER_JOINT_SPEED_MAX,
    StartupConfig,
)
from haptwin.control.laws.master_cap import MasterCap, handle_force
from haptwin.sim.world import SimConfig, TwinWorld

#: The hand: a spring [N/m] and damper [N·s/m] on the handle, its rest point ``DEPTH``
#: [m] into it, pushing with at most ``PUSH_N`` (a person's push, not a vice).
HAND_K, HAND_B, PUSH_N, DEPTH = 1500.0, 40.0, 60.0, 0.1
CAP = MasterCap()


class Hand:
    """A person's hand pushing the handle along ``direction`` with ``PUSH_N``, less once
    the handle has given way by more than ``DEPTH - PUSH_N / HAND_K``."""

    def __init__(self, arm, direction) -> None:
        self.arm = arm
        self.direction = np.asarray(direction, float) / np.linalg.norm(direction)
        self.rest: np.ndarray | None = None

    def press(self, state) -> None:
        self.rest = state.ee_position + self.direction * DEPTH

    def release(self) -> None:
        self.rest = None
        self.arm.clear_wrenches()

    def act(self, state) -> None:
        if self.rest is None:
            return
        v = self.arm.model.jacobian(state.q)[:3] @ state.dq
        force = HAND_K * (self.rest - state.ee_position)
        size = float(np.linalg.norm(force))
        force = force * min(1.0, PUSH_N / size) - HAND_B * v if size > 0 else -HAND_B * v
        self.arm.apply_wrench("ee", np.concatenate((force, np.zeros(3))))


def record(phase: Phase, t: float, q: np.ndarray) -> np.ndarray:
    r = np.zeros(RECORD_WIDTH)
    r[RECORD["time"]], r[RECORD["phase"]] = t, phase
    r[RECORD["tick"]] = round(t * 1000)
    r[RECORD["q"]] = q
    return r


@pytest.fixture()
def rig():
    world = TwinWorld(SimConfig(seed=1))
    neutral = world.master.read().q.copy()
    return world, neutral


def within_cap(tau: np.ndarray, arm, q: np.ndarray) -> float:
    """The handle force [N] of ``tau``; asserts both bounds of the cap."""
    assert np.all(np.abs(tau) <= np.asarray(CAP.tau_max) + 1e-9)
    force = float(np.linalg.norm(handle_force(tau, arm.model.jacobian(q))))
    assert force <= CAP.force_max + 1e-6
    return force


def tick(world, loop, hand, peer_phase, peer_q, confirm=()):
    state = world.master.read()
    hand.act(state)
    if loop.awaiting in confirm:
        assert loop.confirm(loop.awaiting)
    tau = loop.step(state, record(peer_phase, state.time, peer_q), state.time)
    world.master.write(tau)
    world.slave.write(np.zeros(7))
    world.step()
    return state, tau


def test_cap_every_phase_holds_the_master_within_its_cap_under_a_60_n_push(rig):
    world, neutral = rig
    world.reset(q_master=neutral + np.array([0.2, 0, 0, 0, 0, 0, 0]))
    coupling = CouplingConfig(condition=Condition.POSITION)
    loop = ArmLoop("master", world.master, coupling, StartupConfig(), neutral)
    hand = Hand(world.master, [0.0, 1.0, -0.3])
    go = (Motion.APPROACH, Motion.RESUME)
    # (the slave's phase, the master's, the slave's q): starting, at neutral, aligning,
    # then coupled with the slave held 0.3 rad away (position coupling pulls hard)
    lagging = neutral + np.array([0.3, 0, 0, 0, 0, 0, 0])
    schedule = [
        (Phase.TO_NEUTRAL, Phase.TO_NEUTRAL, neutral),
        (Phase.TO_NEUTRAL, Phase.AT_NEUTRAL, neutral),
        (Phase.AT_NEUTRAL, Phase.ALIGN, neutral),
        (Phase.COUPLED, Phase.COUPLED, lagging),
    ]
    pushed: dict[Phase, float] = {}
    for peer_phase, expected, peer_q in schedule:
        for _ in range(10000):  # reach the phase (confirming each motion)
            if loop.phase is expected and loop.awaiting is Motion.NONE:
                break
            tick(world, loop, hand, peer_phase, peer_q, go)
        assert loop.phase is expected and not loop.safety.faults, loop.reason
        if expected is Phase.TO_NEUTRAL:  # into the move first
            for _ in range(500):
                tick(world, loop, hand, peer_phase, peer_q, go)
        hand.press(world.master.read())
        strongest, scale = 0.0, 1.0
        for _ in range(600):  # 0.6 s of the hand pushing
            state, tau = tick(world, loop, hand, peer_phase, peer_q)
            strongest = max(strongest, within_cap(tau, world.master, state.q))
            scale = min(scale, loop.cap_scale)
            assert loop.phase is expected
        hand.release()
        for _ in range(300):  # and after it lets go
            state, tau = tick(world, loop, hand, peer_phase, peer_q)
            within_cap(tau, world.master, state.q)
        pushed[expected] = strongest
        assert not loop.safety.faults, loop.reason
        if expected is not Phase.TO_NEUTRAL:  # holding against the hand: the cap bit
            assert scale < 0.95, (expected, strongest, scale)
    assert set(pushed) == {Phase.TO_NEUTRAL, Phase.AT_NEUTRAL, Phase.ALIGN, Phase.COUPLED}


def test_pause_under_push_holds_without_fighting_and_resumes_on_the_console_s_word(rig):
    world, neutral = rig
    world.reset(q_master=neutral + np.array([0.3, 0, 0, 0, 0, 0, 0]))
    loop = ArmLoop("master", world.master, CouplingConfig(), StartupConfig(), neutral)
    hand = Hand(world.master, [0.0, -1.0, 0.0])
    fastest_joint = fastest_handle = 0.0
    for _ in range(1200):  # confirmed, then 1 s into the slow move
        state, _ = tick(world, loop, hand, Phase.TO_NEUTRAL, neutral, (Motion.APPROACH,))
        fastest_joint = max(fastest_joint, float(np.max(np.abs(state.dq))))
        v = world.master.model.jacobian(state.q)[:3] @ state.dq
        fastest_handle = max(fastest_handle, float(np.linalg.norm(v)))
    assert loop.awaiting is Motion.NONE and loop._stage == "approach"
    hand.press(world.master.read())
    ticks = 0
    while loop.awaiting is not Motion.RESUME and ticks < 400:
        tick(world, loop, hand, Phase.TO_NEUTRAL, neutral)
        ticks += 1
    assert loop.awaiting is Motion.RESUME and loop.phase is Phase.TO_NEUTRAL
    assert ticks < 100  # within 100 ms of the push
    assert not loop.confirm(Motion.APPROACH)  # only the word to resume counts
    moved = world.master.read().ee_position.copy()
    threshold = np.asarray(StartupConfig().push_torque)
    for k in range(500):  # the hand keeps pushing: the arm gives way, it does not fight
        state, tau = tick(world, loop, hand, Phase.TO_NEUTRAL, neutral)
        if k >= 400:  # it pushes back no harder than a push it would not notice
            assert np.all(np.abs(tau) <= threshold), tau
    given = float(np.linalg.norm(world.master.read().ee_position - moved))
    assert given > 0.02  # [m] it yielded to the hand
    assert loop.awaiting is Motion.RESUME and loop._stage == "paused"
    hand.release()
    for _ in range(300):  # the hand is off: the arm holds where it was left
        tick(world, loop, hand, Phase.TO_NEUTRAL, neutral)
    left = world.master.read().q.copy()
    assert loop.awaiting is Motion.RESUME and not loop.safety.faults
    assert loop.confirm(Motion.RESUME)
    for _ in range(15000):
        tick(world, loop, hand, Phase.TO_NEUTRAL, neutral)
        if loop.phase is Phase.AT_NEUTRAL:
            break
    assert loop.phase is Phase.AT_NEUTRAL and not loop.safety.faults, loop.reason
    assert np.max(np.abs(world.master.read().q - neutral)) < StartupConfig().neutral_tolerance
    assert np.max(np.abs(left - neutral)) > 0.05  # it went on from where the hand left it
    # the move before the push kept to the master's slow speeds (PD tracking's margin)
    assert fastest_joint < 1.2 * MASTER_JOINT_SPEED_MAX
    assert fastest_handle < 1.2 * MASTER_HANDLE_SPEED_MAX


class StillDriver:
    """An arm that stands where it is put (no robot: the check runs before any motion)."""

    name = "fake"

    def __init__(self) -> None:
        from haptwin.control.model import ArmModel

        self.model = ArmModel()

    def write(self, tau) -> None:
        pass


def standing(q, t):
    from haptwin.control.arm.arm_state import ArmState

    z = np.zeros(7)
    return ArmState(t, np.asarray(q, float), z, z, z, np.zeros(3), np.eye(3))


def run_check(keepout, start, neutral, ticks=300):
    """The master at ``start`` checking its move to ``neutral`` for ``ticks`` ticks."""
    loop = ArmLoop(
        "master", StillDriver(), CouplingConfig(), StartupConfig(), neutral, keepout=keepout
    )
    for k in range(1, ticks):
        t = k * 1e-3
        tau = loop.step(standing(start, t), record(Phase.TO_NEUTRAL, t, neutral), t)
    return loop, tau


def test_the_master_path_check_refuses_a_move_through_the_keep_out_box_and_its_table():
    from haptwin.control.arm.path_check import Keepout, master_keepout
    from haptwin.control.arm.safety import Fault
    from haptwin.control.lab_config import ArmSpec, KeepOutBox

    neutral = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    start = neutral + np.array([1.0, 0, 0, 0, 0, 0, 0])  # the handle sweeps round the base
    # a box on the person's side that the handle's sweep passes through (not its ends)
    box = KeepOutBox(min=(0.45, 0.2, 0.0), max=(0.7, 0.4, 0.5))
    spec = ArmSpec("fr3", "a", keep_out=box)
    loop, tau = run_check(master_keepout(spec, table_height=-0.1), start, neutral)
    assert loop.safety.faults == (Fault.STARTUP,)
    assert "master's move to its neutral pose refused" in loop.reason
    assert "would come" in loop.reason and "keep-out box on the person's side" in loop.reason
    assert loop.awaiting is Motion.NONE and np.allclose(tau, 0.0)  # nothing moved
    # without the box the same move is offered for the console's word
    loop, _ = run_check(master_keepout(ArmSpec("fr3", "a"), table_height=-0.1), start, neutral)
    assert loop.awaiting is Motion.APPROACH and not loop.safety.faults
    # a table above the handle's path (0.21 m) refuses it, naming the table
    loop, _ = run_check(Keepout.of_master(table_z=0.25), start, neutral)
    assert "the table" in loop.reason and loop.safety.faults == (Fault.STARTUP,)


def test_the_master_keeps_clear_of_its_own_base():
    from haptwin.control.arm.path_check import BASE_RADIUS, Keepout

    keepout = Keepout.of_master(table_z=-0.1)
    radii = np.array([0.04])
    near = keepout.hit(np.array([[BASE_RADIUS + 0.04 + 0.005, 0.0, 0.2]]), radii)
    assert near is not None and near[1] == "its own base"
    assert near[2] == pytest.approx(0.005)  # 5 mm: inside the 10 mm clearance
    assert keepout.hit(np.array([[BASE_RADIUS + 0.04 + 0.02, 0.0, 0.2]]), radii) is None
    assert keepout.hit(np.array([[0.1, 0.0, 0.45]]), radii) is None  # above the base
