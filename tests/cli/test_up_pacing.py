"""`haptwin up --pacing dedicated` on a machine that allows it no CPU of its own."""

from haptwin.cli import up
from haptwin.cli.main import main
from haptwin.runtime.dedicated_core import CoreOptions


def test_dedicated_pacing_is_refused_before_anything_starts(monkeypatch, capsys):
    neither = CoreOptions(online=(0, 1), isolated=(), rt_runtime_us=950000, can_lift=False)
    monkeypatch.setattr(up.dedicated_core, "options", lambda: neither)
    monkeypatch.setattr(up.StopOnSignals, "install", lambda self: self)  # keep pytest's
    started = []
    monkeypatch.setattr(up, "ControlSupervisor", lambda config: started.append(config))
    assert main(["up", "--pacing", "dedicated", "--token", "t"]) == 2
    err = capsys.readouterr().err
    assert "allows neither" in err and "isolcpus" in err and "sched_rt_runtime_us" in err
    assert started == []


def test_up_with_allow_no_rt_starts_the_arms_without_real_time_and_says_so_in_red(
    monkeypatch, capsys, tmp_path
):
    import haptwin.runtime.lab_supervisor as lab_supervisor
    from haptwin.cli.realtime_checks import missing, realtime_checks

    path = tmp_path / "lab.toml"
    path.write_text(
        '[master]\nrobot = "fr3"\naddress = "10.0.0.2"\n'
        '[slave]\nrobot = "fr3"\naddress = "10.0.0.3"\n'
    )
    monkeypatch.setattr(up.StopOnSignals, "install", lambda self: self)  # keep pytest's
    started = []

    class Arms:  # stands in for the arm processes: records what it was asked to start
        roles = ("master", "slave")

        def __init__(self, config, lab):
            self.lab = lab

        def start(self):
            started.append(self.lab)
            raise up.Stopping("SIGTERM")  # as if stopped at once, before the console

        def stop(self):
            pass

    monkeypatch.setattr(lab_supervisor, "LabSupervisor", Arms)
    args = ["up", "--config", str(path), "--token", "t", "--data", str(tmp_path / "d")]
    assert main([*args, "--allow-no-rt"]) == 0
    assert len(started) == 1 and started[0].allow_no_rt is True
    err = capsys.readouterr().err
    assert "\033[1;31mhaptwin: --allow-no-rt: real-time scheduling is NOT enforced" in err
    if missing(realtime_checks()):  # this machine is no real-time one: refused without it
        assert main(args) == 2 and len(started) == 1
        assert "real arms need a real-time machine" in capsys.readouterr().err


def test_confirm_motions_reaches_the_simulated_loops_and_real_arms_refuse_it(
    monkeypatch, capsys, tmp_path
):
    monkeypatch.setattr(up.StopOnSignals, "install", lambda self: self)  # keep pytest's
    started = []

    class Control:  # stands in for the control process: records its configuration
        def __init__(self, config):
            started.append(config)

        def start(self):
            raise up.Stopping("SIGTERM")  # as if stopped at once, before the console

        def stop(self):
            pass

    monkeypatch.setattr(up, "ControlSupervisor", Control)
    data = ["--data", str(tmp_path / "d"), "--token", "t"]
    assert main(["up", *data]) == 0
    assert main(["up", "--confirm-motions", *data]) == 0
    assert [c.autoconfirm for c in started] == [True, False]  # the simulation's default
    path = tmp_path / "lab.toml"
    path.write_text(
        '[master]\nrobot = "fr3"\naddress = "10.0.0.2"\n'
        '[slave]\nrobot = "fr3"\naddress = "10.0.0.3"\n'
    )
    args = ["up", "--config", str(path), "--confirm-motions", "--allow-no-rt", *data]
    assert main(args) == 2
    assert "--confirm-motions" in capsys.readouterr().err
