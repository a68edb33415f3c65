"""haptwin doctor's real-time checks on a made-up machine (a sysfs tree in tmp_path)."""

import resource

import pytest

from haptwin.cli.realtime_checks import (
    format_checks,
    kernel_kind,
    realtime_checks,
    realtime_ok,
    refusal,
)


def machine(tmp_path, realtime="0", governors=("powersave", "performance"), isolated=""):
    cpu = tmp_path / "sys" / "devices" / "system" / "cpu"
    cpu.mkdir(parents=True)
    for i, gov in enumerate(governors):
        (cpu / f"cpu{i}" / "cpufreq").mkdir(parents=True)
        (cpu / f"cpu{i}" / "cpufreq" / "scaling_governor").write_text(gov + "\n")
    (cpu / "isolated").write_text(isolated + "\n")
    (tmp_path / "sys" / "kernel").mkdir(parents=True)
    (tmp_path / "sys" / "kernel" / "realtime").write_text(realtime + "\n")
    return tmp_path


def limits(rtprio, memlock):
    table = {resource.RLIMIT_RTPRIO: (rtprio, rtprio), resource.RLIMIT_MEMLOCK: (memlock, memlock)}
    return lambda which: table[which]


def by_name(checks):
    return {c["check"]: c for c in checks}


def test_a_desktop_fails_each_required_check_and_says_how_to_fix_it(tmp_path):
    checks = by_name(
        realtime_checks(
            machine(tmp_path), "#1 SMP PREEMPT_DYNAMIC", limits(0, 8 << 20), 1000, "6.8.0-generic"
        )
    )
    kernel = checks["real-time kernel"]
    assert not kernel["ok"] and "PREEMPT_RT" in kernel["fix"] and "lowlatency" in kernel["fix"]
    fifo = checks["SCHED_FIFO rights"]
    assert not fifo["ok"] and "rtprio 99" in fifo["fix"] and fifo["value"] == "rtprio limit 0"
    assert (
        not checks["memlock limit"]["ok"] and "memlock unlimited" in checks["memlock limit"]["fix"]
    )
    governor = checks["cpu governor"]
    assert not governor["ok"] and governor["required"] and "cpu0=powersave" in governor["value"]
    assert "frequency-set -g performance" in governor["fix"]
    assert not checks["isolated cpus"]["ok"] and "isolcpus" in checks["isolated cpus"]["fix"]
    assert not realtime_ok(list(checks.values()))
    text = "\n".join(format_checks(list(checks.values())))
    assert "real-time kernel: MISSING" in text and "cpu governor: MISSING" in text
    refused = refusal(list(checks.values()))
    for name in ("real-time kernel", "SCHED_FIFO rights", "memlock limit", "cpu governor"):
        assert f"  {name}: " in refused  # each missing item, named
    assert "missing here (4)" in refused and "isolated" not in refused  # advice is not
    assert "--allow-no-rt" in refused


def test_a_lab_machine_passes_and_advice_does_not_fail_it(tmp_path):
    inf = resource.RLIM_INFINITY
    lab = machine(tmp_path, realtime="1", governors=("performance", "performance"), isolated="2-3")
    checks = realtime_checks(lab, "#1 SMP PREEMPT_RT", limits(99, inf), euid=1000)
    assert all(c["ok"] and c["fix"] == "" for c in checks)
    not_isolated = machine(tmp_path / "b", realtime="1", governors=("performance",))
    checks = realtime_checks(not_isolated, "#1 SMP PREEMPT_RT", limits(99, inf), euid=1000)
    assert realtime_ok(checks) and refusal(checks) == ""  # isolation is advice only


def test_a_virtual_machine_without_cpufreq_cannot_show_its_governor(tmp_path):
    inf = resource.RLIM_INFINITY
    vm = machine(tmp_path, realtime="1", governors=())
    checks = by_name(realtime_checks(vm, "PREEMPT_RT", limits(99, inf), euid=1000))
    assert not checks["cpu governor"]["ok"] and "no cpufreq" in checks["cpu governor"]["value"]


def test_a_lowlatency_kernel_counts_as_real_time_and_a_generic_one_does_not():
    assert kernel_kind("#1 SMP PREEMPT_RT", "6.8.1-rt", None, "") == "PREEMPT_RT"
    assert kernel_kind("#1 SMP PREEMPT", "6.8.0-1-generic", "1", "") == "PREEMPT_RT"
    assert kernel_kind("#1 SMP PREEMPT_DYNAMIC", "6.8.0-31-lowlatency", None, "") == "lowlatency"
    assert kernel_kind("#1 SMP PREEMPT_DYNAMIC", "6.8.0", None, "ro preempt=full") == "lowlatency"
    assert kernel_kind("#1 SMP PREEMPT_DYNAMIC", "6.8.0", None, "ro preempt=none") == ""
    assert kernel_kind("#1 SMP PREEMPT_DYNAMIC", "6.8.0-31-generic", None, "") == ""


@pytest.mark.parametrize("allowed", [True, False])
def test_allow_no_rt_passes_a_desktop_and_is_said(tmp_path, allowed):
    checks = realtime_checks(machine(tmp_path), "generic", limits(0, 0), euid=1000)
    assert realtime_ok(checks, allowed) is allowed
    assert any("NOT enforced" in line for line in format_checks(checks, allowed)) is allowed


def test_root_needs_no_limits(tmp_path):
    checks = by_name(realtime_checks(machine(tmp_path), "PREEMPT_RT", limits(0, 0), euid=0))
    assert checks["SCHED_FIFO rights"]["ok"] and checks["memlock limit"]["ok"]
