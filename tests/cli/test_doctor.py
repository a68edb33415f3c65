import json
import subprocess
import sys

from haptwin.cli.doctor import run_doctor
from haptwin.cli.main import main


def test_doctor_json_from_the_console_script_reports_a_healthy_install():
    out = subprocess.run(
        [sys.executable, "-m", "haptwin.cli.main", "doctor", "--json"],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    report = json.loads(out.stdout)  # exactly one JSON object on stdout
    assert report["ok"] is True
    assert report["arms"]["master"]["dof"] == report["arms"]["slave"]["dof"] == 7
    assert 0.09 < report["arms"]["slave"]["payload_kg"] < 0.11
    assert report["gravity_max_abs_diff_nm"] < 1e-6
    assert report["step_us"] > 0
    for name in ("table", "start_hole", "puck", "finish_hole", "peg"):
        assert name in report["task_objects"]
    assert sum(n.startswith("obstacle") for n in report["task_objects"]) >= 3


def test_doctor_fails_when_the_models_disagree(monkeypatch, capsys):
    import haptwin.cli.doctor as doctor

    monkeypatch.setattr(doctor, "gravity_disagreement", lambda world, samples: 0.5)
    assert run_doctor()["ok"] is False
    assert main(["doctor"]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_doctor_with_a_lab_file_says_which_driver_package_is_missing(tmp_path, capsys):
    import importlib.util

    path = tmp_path / "lab.toml"
    path.write_text(
        '[master]\nrobot = "panda"\naddress = "10.0.0.2"\n'
        '[slave]\nrobot = "panda"\naddress = "10.0.0.3"\n'
    )
    code = main(["doctor", "--config", str(path), "--allow-no-rt"])  # the packages only
    out = capsys.readouterr().out
    if importlib.util.find_spec("panda_py") is None:
        assert code == 1
        assert "lab master: panda at 10.0.0.2, panda_py MISSING: pip install -e '.[panda]'" in out
    else:
        assert code == 0 and "panda_py found" in out


def test_doctor_says_what_dedicated_core_pacing_would_get_here():
    from haptwin.cli.doctor import format_dedicated_core
    from haptwin.runtime.dedicated_core import CoreOptions

    def line(**kw):
        base = {"online": (0, 1, 2, 3), "isolated": (), "rt_runtime_us": 950000, "can_lift": False}
        return format_dedicated_core(CoreOptions(**{**base, **kw}).as_dict())

    assert "not available" in line() and "isolcpus" in line()
    assert "isolated CPU 3" in line(isolated=(3,))
    assert "lifted while it runs (now 950000" in line(can_lift=True)
    assert "already off" in line(rt_runtime_us=-1)
    report = run_doctor()
    assert set(report["dedicated_core"]) >= {"usable", "isolated_cpus", "sched_rt_runtime_us"}


def test_doctor_and_up_refuse_torque_coupling_over_a_slow_link_without_passivity(tmp_path, capsys):
    path = tmp_path / "lab.toml"
    path.write_text(
        '[master]\nrobot = "fr3"\naddress = "10.0.0.2"\n'
        '[slave]\nrobot = "fr3"\naddress = "10.0.0.3"\n'
        '[coupling]\ncondition = "torque"\n[link]\nmax_delay_ms = 50\n'
    )
    for command in ("doctor", "up"):
        assert main([command, "--config", str(path)]) == 2  # before anything connects
        err = capsys.readouterr().err
        assert f"haptwin {command}: passivity:" in err and "50 ms" in err


LAB_FILE = (
    '[master]\nrobot = "fr3"\naddress = "10.0.0.2"\n[slave]\nrobot = "fr3"\naddress = "10.0.0.3"\n'
)


def test_doctor_refuses_a_lab_file_on_this_machine_naming_each_missing_item(tmp_path, capsys):
    from haptwin.cli.realtime_checks import missing, realtime_checks

    gone = missing(realtime_checks())
    if not gone:
        import pytest

        pytest.skip("this machine is set up for real time: nothing to refuse")
    path = tmp_path / "lab.toml"
    path.write_text(LAB_FILE)
    assert main(["doctor", "--config", str(path)]) == 2
    out = capsys.readouterr().out
    assert "REFUSED: real arms need a real-time machine" in out
    refused = out.split("REFUSED:")[1]
    for check in gone:  # each one, with its fix
        assert f"  {check['check']}: {check['value']}\n      fix: {check['fix']}" in refused
    assert "--allow-no-rt" in refused
    # --allow-no-rt passes the same machine and says so; the refusal is gone
    code = main(["doctor", "--config", str(path), "--allow-no-rt"])
    out = capsys.readouterr().out
    assert code != 2 and "REFUSED" not in out
    assert "--allow-no-rt: real time NOT enforced" in out
    for check in gone:  # still shown, as missing
        assert f"  {check['check']}: MISSING" in out


def test_up_refuses_real_arms_on_this_machine_before_anything_starts(tmp_path, capsys):
    from haptwin.cli.realtime_checks import missing, realtime_checks

    gone = missing(realtime_checks())
    if not gone:
        import pytest

        pytest.skip("this machine is set up for real time: nothing to refuse")
    path = tmp_path / "lab.toml"
    path.write_text(LAB_FILE)
    code = main(["up", "--config", str(path), "--data", str(tmp_path / "data"), "--port", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "haptwin up: real arms need a real-time machine" in err
    for check in gone:
        assert f"  {check['check']}: {check['value']}" in err
    assert "connecting to the real arms" not in capsys.readouterr().out
    assert not (tmp_path / "data").exists()  # nothing written, nothing started
