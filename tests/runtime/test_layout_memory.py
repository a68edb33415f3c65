"""A supervisor remembers the console's obstacle edits for a process started again
(``supervisor_base.with_layout_edit``), as it remembers the link."""

from haptwin.control.ipc import commands as cmd
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor_base import with_layout_edit


def _xy(config: ProcessConfig) -> dict[str, tuple[float, float]]:
    return {o.name: tuple(o.xy) for o in config.sim.scene.layout.obstacles}


def test_an_obstacle_edit_reaches_the_config_a_restarted_process_runs():
    config = ProcessConfig()
    name = config.sim.scene.layout.obstacles[0].name
    moved = with_layout_edit(config, cmd.MoveObstacle(name, 0.66, -0.02))
    assert _xy(moved)[name] == (0.66, -0.02)
    assert _xy(config)[name] != (0.66, -0.02)  # a new config; the old one unchanged
    removed = with_layout_edit(moved, cmd.RemoveObstacle(name))
    assert name not in _xy(removed)
    assert moved.coupling == config.coupling and moved.link == config.link


def test_other_commands_and_edits_this_layout_refuses_leave_the_config_as_it_was():
    config = ProcessConfig()
    assert with_layout_edit(config, cmd.SetCondition("torque")) is config
    assert with_layout_edit(config, cmd.RemoveObstacle("no_such_obstacle")) is config
