import struct
import subprocess
import sys

from haptwin.runtime import realtime
from haptwin.runtime.realtime import CpuLatencyRequest


def test_lock_memory_locks_pages_or_says_it_could_not():
    # In a child process: a lock would otherwise stay on the test runner.
    code = (
        "from haptwin.runtime.realtime import lock_memory; ok = lock_memory(); "
        "lck = [l for l in open('/proc/self/status') if l.startswith('VmLck')][0].split()[1]; "
        "print(ok, int(lck))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    ok, locked_kb = out.stdout.split()
    assert ok in ("True", "False")
    assert (int(locked_kb) > 0) == (ok == "True")


def test_latency_request_writes_the_value_and_withdraws_on_close(tmp_path, monkeypatch):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    monkeypatch.setattr(realtime, "CPU_LATENCY_DEVICE", str(device))
    request = CpuLatencyRequest(0)
    assert request.active
    assert struct.unpack("i", device.read_bytes()) == (0,)
    request.close()
    assert not request.active
    request.close()  # idempotent


def test_latency_request_without_the_device_is_inactive(tmp_path, monkeypatch):
    monkeypatch.setattr(realtime, "CPU_LATENCY_DEVICE", str(tmp_path / "missing"))
    assert not CpuLatencyRequest(0).active


def test_fifo_priority_never_lowers_a_higher_one_libfranka_set(monkeypatch):
    calls = []
    monkeypatch.setattr(realtime.os, "sched_getscheduler", lambda pid: realtime.os.SCHED_FIFO)
    monkeypatch.setattr(realtime.os, "sched_getparam", lambda pid: realtime.os.sched_param(99))
    monkeypatch.setattr(realtime.os, "sched_setscheduler", lambda *a: calls.append(a))
    assert realtime.fifo_priority(50) and calls == []  # 99 kept
    monkeypatch.setattr(realtime.os, "sched_getparam", lambda pid: realtime.os.sched_param(10))
    assert realtime.fifo_priority(50) and calls[0][2].sched_priority == 50  # 10 raised
    monkeypatch.setattr(realtime.os, "sched_getscheduler", lambda pid: realtime.os.SCHED_OTHER)
    assert realtime.fifo_priority(50) and len(calls) == 2


def test_raise_this_thread_raises_only_the_calling_thread():
    # In a child process: the test runner's threads stay as they are.
    code = """
import os, threading
from haptwin.runtime.realtime import raise_this_thread
seen = {}
def child():
    seen["child"] = os.sched_getscheduler(threading.get_native_id())
def raised():
    seen["got"] = raise_this_thread(5, -5)
    tid = threading.get_native_id()
    seen["policy"] = os.sched_getscheduler(tid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
    seen["nice"] = os.getpriority(os.PRIO_PROCESS, tid)
    t = threading.Thread(target=child); t.start(); t.join()
t = threading.Thread(target=raised); t.start(); t.join()
print(seen["got"], seen["policy"] == os.SCHED_FIFO, seen["nice"], seen["child"] == os.SCHED_OTHER,
      os.sched_getscheduler(0) == os.SCHED_OTHER)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    got, *rest = out.stdout.rsplit(maxsplit=4)
    fifo, nice, child_normal, main_normal = rest
    assert child_normal == "True" and main_normal == "True"  # only the calling thread
    if got == "fifo 5":
        assert fifo == "True"
    elif got == "nice -5":
        assert fifo == "False" and nice == "-5"
    else:
        assert got == "normal" and fifo == "False" and nice == "0"
