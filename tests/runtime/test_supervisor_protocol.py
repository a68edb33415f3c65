"""The console takes either supervisor through one protocol (``supervisor_base.Supervisor``)."""

import inspect

import pytest

from haptwin.control.lab_config import ArmSpec, LabConfig
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.runtime.supervisor_base import ControlProcessDown, Supervisor, SupervisorBase
from haptwin.server.app import create_app


def _unstarted(kind: str):
    config = ProcessConfig()
    if kind == "sim":
        return ControlSupervisor(config)
    lab = LabConfig(ArmSpec("fr3", "127.0.0.1"), ArmSpec("fr3", "127.0.0.2"), allow_no_rt=True)
    return LabSupervisor(config, lab)


@pytest.mark.parametrize("kind", ["sim", "lab"])
def test_both_supervisors_have_everything_the_console_uses(kind):
    supervisor = _unstarted(kind)  # nothing spawned, nothing connected
    assert isinstance(supervisor, SupervisorBase)
    wanted = (
        set(Supervisor.__annotations__)
        | {n for n, v in vars(Supervisor).items() if not n.startswith("_") and callable(v)}
        | {n for n, v in vars(Supervisor).items() if isinstance(v, property)}
    )
    assert {"config", "send", "estop", "reader", "status", "alive", "ring"} <= wanted
    missing = {n for n in wanted if not hasattr(supervisor, n)}
    assert not missing, f"{type(supervisor).__name__} lacks {sorted(missing)}"
    assert supervisor.alive is False and supervisor.ring is None and supervisor.latched() == []
    with pytest.raises(ControlProcessDown, match="was started"):
        supervisor.reader()


def test_create_app_is_typed_with_the_protocol_not_one_supervisor():
    hint = inspect.signature(create_app).parameters["supervisor"].annotation
    assert hint in (Supervisor, "Supervisor")
