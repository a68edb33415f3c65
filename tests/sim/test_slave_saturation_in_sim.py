"""The slave's saturation on the simulated twin: driven fast into the table under position
coupling, it keeps to its velocity bound and yields at its contact force limit."""

import numpy as np

from haptwin.control.arm.ik import solve_ik
from haptwin.control.arm.slave_side import SlaveSide
from haptwin.control.config import Condition, CouplingConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import field
from haptwin.control.laws.slave_saturation import Saturation, SaturationConfig
from haptwin.control.link.packets import MasterPacket
from haptwin.sim.session import SimSession
from haptwin.sim.world import SimConfig, TwinWorld

PLUNGE_S = 0.35  # [s] the master's plunge, far quicker than the slave may follow


def test_saturation_the_slave_driven_into_the_table_keeps_its_bounds_and_yields():
    world = TwinWorld(SimConfig(seed=1))
    q0 = world.neutral_q.copy()
    q0[1] -= 0.25  # the peg 16 cm above the table
    world.reset(q0, q0)
    start = world.slave.read()
    below = start.ee_position + np.array([0.05, 0.0, 0.0])
    below[2] = world.layout.table_height - 0.25  # a master reaching through the table
    q_goal = solve_ik(world.slave.model, below, start.ee_rotation, q0)
    config = SaturationConfig()
    side = SlaveSide(world.slave.model, CouplingConfig(condition=Condition.POSITION), 0.001)
    master_fastest = slave_fastest = 0.0
    flags, forces = Saturation.NONE, []
    for k in range(1500):
        s = world.slave.read()
        x = min(k * 1e-3 / PLUNGE_S, 1.0)  # the master's minimum-jerk plunge
        q_m = q0 + x**3 * (10 - 15 * x + 6 * x**2) * (q_goal - q0)
        dq_m = 30 * x**2 * (1 - x) ** 2 / PLUNGE_S * (q_goal - q0)
        out = side.step(s, MasterPacket(time=s.time, q=q_m, dq=dq_m), s.time)
        world.slave.write(out.tau)
        world.master.write(np.zeros(7))
        world.step()
        forces.append(world.slave_contact_force())
        master_fastest = max(master_fastest, float(np.max(np.abs(dq_m[:4]))))
        slave_fastest = max(slave_fastest, float(np.max(np.abs(s.dq[:4]))))
        flags |= Saturation(out.saturation)
        assert not s.errors and not out.faults  # no reflex: the slave gave way in time
    upper = max(config.dq_max_upper[:4])
    assert master_fastest > 1.5 * upper  # the master went far beyond the slave's bound
    assert slave_fastest < 1.1 * upper  # the slave kept to it (its PD's slack)
    touched = int(np.argmax(np.array(forces) > 1.0))
    assert touched > 0  # the peg met the table
    settled = np.array(forces[touched + 200 :])  # 0.2 s after the impact
    assert np.mean(settled) < 1.2 * config.contact_force_max
    assert np.max(settled) < 2.0 * config.contact_force_max  # (it bounces on the table)
    assert flags == Saturation.VELOCITY | Saturation.ACCELERATION | Saturation.CONTACT
    assert side.reference.count > 100


def test_saturation_shows_in_the_simulation_s_telemetry():
    tight = SaturationConfig(
        dq_max_lower=(0.01,) * 7,
        dq_max_upper=(0.01,) * 7,
        ddq_max_lower=(0.1,) * 7,
        ddq_max_upper=(0.1,) * 7,
    )
    coupling = CouplingConfig(condition=Condition.POSITION, saturation=tight)
    session = SimSession(coupling=coupling, calibrate=False)
    for _ in range(20):  # align, then coupled
        row = session.tick()
    assert session.pair.coupled and field(row, "saturation_count_s") == 0
    hand = field(row, "x_m").copy()
    session.apply(cmd.SetHandTarget(*(hand + [0.0, 0.05, 0.05]).tolist()))
    bits = 0
    for _ in range(600):
        row = session.tick()
        bits |= int(field(row, "saturation_s"))
    assert bits & Saturation.VELOCITY
    assert field(row, "saturation_count_s") > 10
