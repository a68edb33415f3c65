"""A lab's neutral pose while its start hole is not registered on the table: both arms
take the approach pose above the hole (``arm_process.neutral_pose``), so that neither
descends into a hole whose place was never measured and the arms couple above the board."""

import numpy as np

from haptwin.control.arm.neutral import neutral_q
from haptwin.control.lab_config import ArmSpec, LabConfig
from haptwin.runtime.arm_process import ArmProcessConfig, lab_models, neutral_pose
from haptwin.runtime.process import ProcessConfig


def _config(role: str, registered: bool) -> ArmProcessConfig:
    lab = LabConfig(ArmSpec("fr3", "10.0.0.2"), ArmSpec("fr3", "10.0.0.3"), registered=registered)
    return ArmProcessConfig(role, lab, ProcessConfig())


def test_unregistered_layout_puts_both_arms_above_the_start_hole_and_a_registered_one_in_it():
    slave = lab_models(_config("slave", True))["slave"]
    layout = ProcessConfig().sim.scene.layout
    in_hole = neutral_q(layout, slave)
    for role in ("master", "slave"):
        np.testing.assert_allclose(neutral_pose(_config(role, True), slave), in_hole)
    above = neutral_pose(_config("slave", False), slave)
    np.testing.assert_allclose(neutral_pose(_config("master", False), slave), above)
    tip, bottom = slave.ee_pose(above)[0], slave.ee_pose(in_hole)[0]
    top = layout.table_height + layout.start_hole.height
    np.testing.assert_allclose(tip[:2], bottom[:2], atol=1e-6)  # over the hole's axis
    assert abs(tip[2] - top - 0.03) < 1e-6  # approach_height above the block
    # the day-one default: not registered
    assert LabConfig(ArmSpec("fr3", "a"), ArmSpec("fr3", "b")).registered is False
