"""Start-up refused before any robot answers: the console gets one message per arm."""

import time

import pytest

from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlProcessDown
from tests.fci.lab_steps import franky_lab

pytestmark = pytest.mark.fci


def test_arms_that_do_not_answer_are_named_with_what_to_check(fr3_library):
    # Loopback addresses where nothing listens: libfranka's connection is refused.
    lab = franky_lab("127.0.0.8", "127.0.0.9")
    supervisor = LabSupervisor(ProcessConfig(), lab)
    start = time.monotonic()
    with pytest.raises(ControlProcessDown) as refused:
        supervisor.start(timeout=60)
    message = str(refused.value)
    assert "master: could not connect to the fr3 at 127.0.0.8" in message
    assert "slave: could not connect to the fr3 at 127.0.0.9" in message
    assert "FCI is activated in Desk" in message
    assert not supervisor.alive and supervisor.link is None  # everything released
    assert time.monotonic() - start < 60
