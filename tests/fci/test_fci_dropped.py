"""The torque-rate limit against the command the robot received (``tau_J_d``), with
commands lost on the way: on franky-sim every 3rd command to the slave is lost (the robot
keeps the one before: ``tests.helpers.dropped_commands``). A scripted hand moves the master
quickly, the slave follows in position coupling, and an e-stop mid-motion ramps the
slave's command down at the rate limit: every command that left its process is within
one tick's rate of what the robot had received, also right after a lost one, where a
limit from the last command sent would have stepped twice that. This module serves its
own two FR3s.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import TrialState, field
from haptwin.control.lab_config import StartupConfig
from haptwin.control.limits import TorqueLimits
from haptwin.runtime.arm_process import ArmProcessConfig, lab_models
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.process import ProcessConfig
from haptwin.sim.scene import SceneConfig
from haptwin.sim.world import SimConfig
from tests.fci.lab_steps import couple, franky_lab
from tests.fci.test_fci import FRANKY_SIM_LOST_S, NEUTRAL_Q, faults, franky_sim_process, wait_for
from tests.fci.test_fci import why as arms
from tests.fci.test_trial_on_franky import free_space_layout
from tests.helpers.arm_wraps import ArmWraps
from tests.helpers.dropped_commands import Drops
from tests.helpers.scripted_hand import HandScript

pytestmark = pytest.mark.fci

HOSTS = ("127.0.0.17", "127.0.0.18")
EVERY = 3


@pytest.fixture(scope="module")
def lab(fr3_library):
    from tests.fci.conftest import serving

    config = franky_lab(
        HOSTS[0],
        HOSTS[1],
        # One in three lost is far below what a robot tolerates: the watch is widened so
        # that the losses, not the watch, are what the test sees.
        startup=StartupConfig(
            neutral_q=NEUTRAL_Q, lost_command_s=FRANKY_SIM_LOST_S, min_success_rate=0.5
        ),
    )
    slave = lab_models(ArmProcessConfig("slave", config, ProcessConfig()))["slave"]
    layout = free_space_layout(slave.ee_pose(np.array(NEUTRAL_Q))[0])
    s = layout.start_hole
    up = layout.at(s.xy, s.height + 0.08)[2]
    path = [[*s.xy, up], [s.xy[0] - 0.1, s.xy[1] - 0.15, up]]
    with serving(HOSTS):
        wrap = ArmWraps(hand=HandScript(path, segment_s=0.6), drops=Drops("slave", EVERY))
        supervisor = LabSupervisor(
            franky_sim_process(sim=SimConfig(scene=SceneConfig(layout=layout))), config, wrap=wrap
        )
        supervisor.start()
        try:
            yield supervisor
        finally:
            supervisor.stop()


def test_every_command_is_rate_limited_from_what_the_robot_received(lab):
    assert couple(lab, 90), arms(lab)
    lab.send(cmd.SetCondition("position"))
    slave = lab.reader("slave")
    lab.send(cmd.StartTrial())  # the hand takes the master along its path

    def running() -> bool:
        return int(field(lab.reader().latest(), "trial_state")) == TrialState.RUNNING

    assert wait_for(running, 30, 0.01), arms(lab)
    time.sleep(0.4)  # mid-way along the fast segment
    lab.send(cmd.EStop())
    assert wait_for(lambda: "estop" in faults(lab)["slave"], 2.0), arms(lab)
    time.sleep(1.0)
    rows = slave.poll()
    sent, received = field(rows, "tau_cmd_s"), field(rows, "tau_J_d_s")
    # Commands the robot did not have at the next state: its echo is not the command sent
    # the tick before (lost, or, as franky-sim often answers a state late, still coming).
    lost = np.max(np.abs(received[1:] - sent[:-1]), axis=1) > 1e-4
    step = TorqueLimits().safe_step(0.001)
    change = np.max(np.abs(sent - received), axis=1)
    print(
        f"{len(rows)} ticks, {int(lost.sum())} not yet received, largest change from the echo "
        f"{change.max():.4f} N·m, from the last sent "
        f"{np.max(np.abs(np.diff(sent, axis=0))):.4f} N·m"
    )
    assert lost.sum() >= 20, (lost.sum(), len(rows))
    # Every command is within one tick's rate of what the robot had received ...
    assert change.max() <= step + 1e-6, change.max()
    # ... also where the limit bit right after one the robot did not have (the ramps).
    after_loss = change[1:][lost]
    assert np.any(after_loss > 0.9 * step), np.sort(after_loss)[-5:]
    lab.send(cmd.Reset())
    assert wait_for(lambda: faults(lab) == {"master": [], "slave": []}, 3.0), arms(lab)
