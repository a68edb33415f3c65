"""What a control process does when its loop keeps running late: latch or report.

The loop is made late on purpose: the control process is stopped (SIGSTOP) for a few
milliseconds, twenty times, which makes twenty of about sixty ticks late, far above
the overrun's ten in a hundred. Each case starts its own process, one at a time.
"""

import os
import signal
import time

import pytest

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import FAULT_BITS, field, unbits
from haptwin.errors import ConfigError
from haptwin.runtime.config_file import load_config
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor

# Runs alone, after the other tests (tests/xdist_phases.py):
# counts late ticks that it causes itself.
pytestmark = pytest.mark.alone


def _faults(row) -> set[str]:
    return set(unbits(field(row, "faults_m"), FAULT_BITS)) | set(
        unbits(field(row, "faults_s"), FAULT_BITS)
    )


def _stall(pid: int, times: int = 20, stop_s: float = 0.003) -> None:
    for _ in range(times):
        os.kill(pid, signal.SIGSTOP)
        time.sleep(stop_s)
        os.kill(pid, signal.SIGCONT)
        time.sleep(0.002)


@pytest.mark.parametrize("policy", ["latch", "report"])
def test_a_loop_made_late_latches_an_overrun_only_when_told_to(policy):
    with ControlSupervisor(ProcessConfig(overrun=policy)) as sup:
        assert sup.status()["overrun"] == policy  # the console's health says which
        reader = sup.reader()
        time.sleep(0.5)
        sup.send(cmd.Reset())  # whatever starting up next to the tests caused
        time.sleep(0.2)
        before = reader.latest()
        _stall(sup.info["pid"])
        time.sleep(0.3)
        after = reader.latest()
        late = field(after, "late_ticks") - field(before, "late_ticks")
        assert late >= 10, late  # the stalls made the loop late, in both cases
        if policy == "latch":
            assert _faults(after) == {"overrun"}
        else:
            assert _faults(after) == set()  # counted, not latched: the arms are not stopped
            assert field(after, "tick") > field(before, "tick")


def test_the_overrun_policy_is_checked_where_it_is_set(tmp_path):
    with pytest.raises(ConfigError, match="overrun"):
        ProcessConfig(overrun="ignore")
    path = tmp_path / "haptwin.toml"
    path.write_text('overrun = "report"\n')
    assert load_config(path)[0].overrun == "report"
    path.write_text('overrun = "sometimes"\n')
    with pytest.raises(ConfigError, match="overrun"):
        load_config(path)
    path.write_text(
        'overrun = "report"\n[master]\nrobot = "fr3"\naddress = "172.16.0.2"\n'
        '[slave]\nrobot = "fr3"\naddress = "172.16.0.3"\n'
    )
    with pytest.raises(ConfigError, match="driver"):
        load_config(path)


def test_a_simulation_reports_late_ticks_by_default_and_real_arms_latch(tmp_path):
    assert ProcessConfig().overrun == "report"
    path = tmp_path / "haptwin.toml"
    path.write_text("seed = 1\n")
    assert load_config(path)[0].overrun == "report"
    path.write_text(
        '[master]\nrobot = "fr3"\naddress = "172.16.0.2"\n'
        '[slave]\nrobot = "fr3"\naddress = "172.16.0.3"\n'
    )
    assert load_config(path)[0].overrun == "latch"
