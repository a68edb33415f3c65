"""The dedicated-core mode's set-up on fake /proc and /sys files: the machine's real
settings are never touched (affinity and FIFO are fakes too)."""

import pytest

from haptwin.runtime.dedicated_core import (
    FIFO_PRIORITY,
    DedicatedCore,
    DedicatedCoreRefused,
    cpu_list,
    options,
)


class Machine:
    """Fake kernel files and the calls the mode makes."""

    def __init__(self, tmp_path, runtime="950000", isolated="", online="0-1", fifo=True):
        self.runtime = tmp_path / "sched_rt_runtime_us"
        self.runtime.write_text(runtime + "\n")
        self.isolated = tmp_path / "isolated"
        self.isolated.write_text(isolated + "\n")
        self.online = tmp_path / "online"
        self.online.write_text(online + "\n")
        self.pinned: list[set[int]] = []
        self.fifo: list[int] = []
        self._fifo_ok = fifo

    def core(self, cpu=None, euid=0) -> DedicatedCore:
        return DedicatedCore(
            cpu,
            rt_runtime=self.runtime,
            isolated=self.isolated,
            online=self.online,
            euid=euid,
            set_affinity=lambda pid, cpus: self.pinned.append(cpus),
            set_fifo=self._set_fifo,
        )

    def _set_fifo(self, priority: int) -> bool:
        if self._fifo_ok:
            self.fifo.append(priority)
        return self._fifo_ok

    def options(self, euid=0):
        return options(self.runtime, self.isolated, self.online, euid)


def test_cpu_lists_as_the_kernel_writes_them():
    assert cpu_list("") == []
    assert cpu_list("3") == [3]
    assert cpu_list("0-1") == [0, 1]
    assert cpu_list("1,3-5,7\n") == [1, 3, 4, 5, 7]


def test_root_without_isolated_cpus_lifts_the_throttle_and_restores_it(tmp_path):
    m = Machine(tmp_path)
    core = m.core()
    grant = core.acquire()
    assert grant == {"cpu": 1, "isolated": False, "rt_throttle": "lifted"}
    assert m.runtime.read_text().strip() == "-1"
    assert m.pinned == [{1}] and m.fifo == [FIFO_PRIORITY]
    core.release()
    assert m.runtime.read_text().strip() == "950000"
    m.runtime.write_text("-1\n")  # released once: a second release writes nothing
    core.release()
    assert m.runtime.read_text().strip() == "-1"


def test_an_isolated_cpu_is_taken_first_and_suffices_without_root(tmp_path):
    m = Machine(tmp_path, isolated="2-3", online="0-3")
    grant = m.core(euid=1000).acquire()
    assert grant == {"cpu": 2, "isolated": True, "rt_throttle": "in force"}
    assert m.runtime.read_text().strip() == "950000"  # a user cannot lift it: untouched
    assert m.pinned == [{2}]


def test_root_on_an_isolated_cpu_also_lifts_the_throttle(tmp_path):
    m = Machine(tmp_path, isolated="3", online="0-3")
    core = m.core()
    assert core.acquire() == {"cpu": 3, "isolated": True, "rt_throttle": "lifted"}
    core.release()
    assert m.runtime.read_text().strip() == "950000"


def test_a_throttle_already_off_is_used_and_left_off(tmp_path):
    m = Machine(tmp_path, runtime="-1")
    core = m.core(euid=1000)
    assert core.acquire()["rt_throttle"] == "already off"
    core.release()
    assert m.runtime.read_text().strip() == "-1"


def test_neither_way_open_refuses_with_what_to_do_and_changes_nothing(tmp_path):
    m = Machine(tmp_path)
    found = m.options(euid=1000)
    assert not found.usable and "isolcpus" in found.refusal() and "root" in found.refusal()
    with pytest.raises(DedicatedCoreRefused, match="neither"):
        m.core(euid=1000).acquire()
    assert m.pinned == [] and m.fifo == []
    assert m.runtime.read_text().strip() == "950000"


def test_a_chosen_cpu_must_be_online_and_isolated_unless_the_throttle_lifts(tmp_path):
    m = Machine(tmp_path, isolated="3", online="0-3")
    with pytest.raises(DedicatedCoreRefused, match="CPU 7 is not online"):
        m.core(cpu=7).acquire()
    with pytest.raises(DedicatedCoreRefused, match="CPU 1 is not isolated"):
        m.core(cpu=1, euid=1000).acquire()
    assert m.pinned == []
    assert m.core(cpu=1).acquire() == {"cpu": 1, "isolated": False, "rt_throttle": "lifted"}


def test_fifo_refused_means_no_pinning_and_no_lifted_throttle(tmp_path):
    m = Machine(tmp_path, fifo=False)
    with pytest.raises(DedicatedCoreRefused, match="SCHED_FIFO"):
        m.core().acquire()
    assert m.pinned == [] and m.runtime.read_text().strip() == "950000"


def test_options_of_an_unreadable_throttle_file(tmp_path):
    m = Machine(tmp_path)
    m.runtime.unlink()
    found = m.options()
    assert found.rt_runtime_us is None and not found.can_lift and not found.usable
    assert found.as_dict()["refusal"]
