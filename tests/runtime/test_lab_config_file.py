import numpy as np
import pytest

from haptwin.control.lab_config import NetLinkConfig
from haptwin.errors import ConfigError
from haptwin.runtime.arm_process import ArmProcessConfig
from haptwin.runtime.config_file import load_config, load_process_config
from haptwin.runtime.link_key import ENV, link_key

LAB = """
seed = 2
[master]
robot = "fr3"
address = "172.16.0.2"
[slave]
robot = "panda"
address = "172.16.0.3"
[coupling]
condition = "position"
[coupling.slave]
kp = [200, 200, 200, 200, 90, 50, 15]
[coupling.torque]
k_tau = [0.5, 0.5, 0.4, 0.5, 0.4, 0.5, 0.5]
[limits]
tau_max = [80, 80, 80, 80, 10, 10, 10]
watchdog_s = 0.05
[payload]
mass = 0.2
com = [0.0, 0.0, 0.03]
[collision]
torque_upper = [50, 50, 45, 45, 40, 35, 30]
[startup]
neutral_q = [0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785]
align_speed = 0.05
[layout]
table_height = -0.12
start_hole = { xy = [0.5, -0.28] }
[[obstacles]]
name = "post"
x = 0.6
y = 0.0
"""


ARMS = '[master]\nrobot = "fr3"\naddress = "a"\n[slave]\nrobot = "fr3"\naddress = "b"\n'


def test_a_lab_file_names_both_arms_gains_limits_payload_and_start_up(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(LAB)
    config, lab = load_config(path)
    assert (lab.master.robot, lab.master.address) == ("fr3", "172.16.0.2")
    assert (lab.slave.robot, lab.slave.address) == ("panda", "172.16.0.3")
    c = config.coupling
    assert c.condition.value == "position" and c.slave.kp[0] == 200 and c.slave.kd[0] == 20
    assert c.torque.k_tau[0] == 0.5
    assert c.safety.limits.tau_max[0] == 80 and c.safety.watchdog_s == 0.05
    assert lab.payload.mass == 0.2 and lab.payload.com == (0.0, 0.0, 0.03)
    assert lab.collision.torque_upper[0] == 50 and lab.collision.torque_lower[0] == 20
    assert lab.startup.align_speed == 0.05 and np.allclose(lab.startup.neutral_q[3], -2.0)
    layout = config.sim.scene.layout
    assert layout.table_height == -0.12 and layout.start_hole.xy == (0.5, -0.28)
    assert [o.name for o in layout.obstacles] == ["post"] and config.sim.seed == 2
    assert load_process_config(path).coupling == c  # the simulation reads the same file


def test_a_file_without_arms_is_the_simulation(tmp_path):
    path = tmp_path / "sim.toml"
    path.write_text('[coupling]\ncondition = "none"\n')
    assert load_config(path)[1] is None


@pytest.mark.parametrize(
    "text, match",
    [
        ('[master]\nrobot = "fr3"\naddress = "a"\n', r"both \[master\] and \[slave\]"),
        (
            '[master]\nrobot = "ur5"\naddress = "a"\n[slave]\nrobot = "fr3"\naddress = "b"\n',
            "unknown robot 'ur5'",
        ),
        (
            '[master]\nrobot = "fr3"\naddress = "a"\n[slave]\nrobot = "fr3"\naddress = "a"\n',
            "two different robots",
        ),
        (
            '[master]\nrobot = "fr3"\naddress = "a"\nport = 3\n[slave]\nrobot = "fr3"\n'
            'address = "b"\n',
            "unknown keys",
        ),
        ("[limits]\ntau_max = [100, 87, 87, 87, 12, 12, 12]\nspeed = 1\n", "unknown keys"),
        ("[coupling.slave]\nkp = [1, 2]\n", "kp"),
        (ARMS + "[startup]\nalign_speed = 3.0\n", "startup.align_speed"),
        (ARMS + "[payload]\nmass = -1\n", "payload.mass"),
        ("[layout]\ntable_height = 0.5\n", "table_height"),
    ],
)
def test_a_bad_lab_value_is_refused_with_its_name(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(path)


def test_a_lab_file_may_put_the_arm_processes_on_a_network_link(tmp_path):
    key = tmp_path / "link.key"
    key.write_text("ab" * 32 + "\n")
    path = tmp_path / "lab.toml"
    path.write_text(
        'passivity = "two-layer"\n'  # torque coupling over a link of 30 ms needs it
        + ARMS
        + f'[limits]\nwatchdog_s = 0.02\n[link]\nendpoint = "tcp/10.0.0.1:7447"\n'
        f'max_delay_ms = 30\nkey_file = "{key}"\n'
    )
    config, lab = load_config(path)
    assert lab.link.endpoint == "tcp/10.0.0.1:7447" and lab.link.max_delay_ms == 30
    # the watchdog waits the link's longest delay longer
    arm = ArmProcessConfig("slave", lab, config, link_key=link_key(lab.link))
    assert arm.coupling().safety.watchdog_s == pytest.approx(0.05)
    assert arm.link_key == bytes.fromhex("ab" * 32)
    # without [link] the arms share memory and keep the watchdog
    _, plain = load_config(_written(tmp_path, ARMS))
    assert plain.link is None


def _written(tmp_path, text: str):
    path = tmp_path / "plain.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("link", "match"),
    [
        ('endpoint = "udp/10.0.0.1:7447"', "link.endpoint"),
        ('endpoint = "tcp/10.0.0.1:70000"', "link.endpoint"),
        ('endpoint = "tcp/:7447"', "link.endpoint"),
        ("max_delay_ms = -1", "link.max_delay_ms"),
        ("max_delay_ms = 5000", "link.max_delay_ms"),
        ('max_delay_ms = "ten"', "link.max_delay_ms"),
        ("port = 7447", "port"),
    ],
)
def test_a_bad_link_value_is_refused_with_its_name(tmp_path, link, match):
    with pytest.raises(ConfigError, match=match):
        load_config(_written(tmp_path, ARMS + "[link]\n" + link + "\n"))


def test_the_link_key_comes_from_its_file_or_the_environment_and_a_bad_one_is_refused(tmp_path):
    assert link_key(NetLinkConfig(), {ENV: "0f" * 16}) == bytes.fromhex("0f" * 16)
    fresh = link_key(NetLinkConfig(), {})
    assert len(fresh) == 32 and fresh != link_key(NetLinkConfig(), {})
    with pytest.raises(ConfigError, match="link.key_file.*cannot read"):
        link_key(NetLinkConfig(key_file=str(tmp_path / "missing.key")), {})
    short = tmp_path / "short.key"
    short.write_text("abcd")
    with pytest.raises(ConfigError, match="at least 32 hex digits"):
        link_key(NetLinkConfig(key_file=str(short)), {})
    with pytest.raises(ConfigError, match="hexadecimal"):
        link_key(NetLinkConfig(), {ENV: "not a key at all, not hex"})


@pytest.mark.parametrize(
    ("head", "condition", "refused"),
    [
        ("", "torque", True),
        ('passivity = "two-layer"\n', "torque", False),
        ('passivity = "tdpa"\n', "torque", False),
        ("", "position", False),
    ],
)
def test_torque_coupling_over_a_slow_lab_link_needs_passivity(tmp_path, head, condition, refused):
    path = tmp_path / "lab.toml"
    path.write_text(
        head + ARMS + f'[coupling]\ncondition = "{condition}"\n[link]\nmax_delay_ms = 50\n'
    )
    if refused:
        with pytest.raises(ConfigError, match="passivity"):
            load_config(path)
    else:
        config, lab = load_config(path)
        assert config.passivity == (head.split('"')[1] if head else "off")


def test_a_simulated_link_slower_than_20_ms_under_torque_coupling_needs_passivity():
    from haptwin.control.config import CouplingConfig
    from haptwin.control.link.delay import LinkConfig
    from haptwin.runtime.process import ProcessConfig

    torque = CouplingConfig(condition="torque")
    with pytest.raises(ConfigError, match="passivity"):
        ProcessConfig(coupling=torque, link=LinkConfig(delay_s=0.1))
    assert ProcessConfig(coupling=torque, link=LinkConfig(delay_s=0.1), passivity="tdpa")
    assert ProcessConfig(coupling=torque, link=LinkConfig(delay_s=0.02))


def test_a_lab_file_gives_the_master_a_keep_out_box_for_the_person_s_side(tmp_path):
    master = '[master]\nrobot = "fr3"\naddress = "a"\n'
    box = "keep_out = { min = [0.7, -1.0, -0.4], max = [2.0, 1.0, 2.0] }\n"
    slave = '[slave]\nrobot = "fr3"\naddress = "b"\n'
    _, lab = load_config(_written(tmp_path, master + box + "table_z = -0.05\n" + slave))
    assert lab.master.keep_out.min == (0.7, -1.0, -0.4)
    assert lab.master.keep_out.max == (2.0, 1.0, 2.0) and lab.master.table_z == -0.05
    _, plain = load_config(_written(tmp_path, ARMS))
    assert plain.master.keep_out is None and plain.master.table_z is None  # the layout's


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ("keep_out = { min = [0.7, -1.0, 2.0], max = [2.0, 1.0, 2.0] }", "exceed min"),
        ("keep_out = { min = [0.7, -1.0], max = [2.0, 1.0, 2.0] }", "master.keep_out.min"),
        ("keep_out = { min = [0.7, -1.0, 0.0] }", "needs both min and max"),
        ("keep_out = { min = [0, 0, 0], max = [9, 1, 1] }", "master.keep_out.max"),
        ("keep_out = { min = [0, 0, 0], max = [1, 1, 1], side = 1 }", "unknown keys"),
        ('keep_out = "left"', "master.keep_out"),
        ("table_z = 0.3", "master.table_z"),
    ],
)
def test_a_bad_keep_out_box_is_refused_with_its_name(tmp_path, entry, match):
    text = (
        f'[master]\nrobot = "fr3"\naddress = "a"\n{entry}\n[slave]\nrobot = "fr3"\naddress = "b"\n'
    )
    with pytest.raises(ConfigError, match=match):
        load_config(_written(tmp_path, text))


def test_only_the_master_takes_a_keep_out_box(tmp_path):
    text = ARMS + "keep_out = { min = [0, 0, 0], max = [1, 1, 1] }\n"  # under [slave]
    with pytest.raises(ConfigError, match="slave.*unknown keys"):
        load_config(_written(tmp_path, text))


def test_a_lab_file_names_cpus_the_gravity_model_a_hand_and_allow_no_rt(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(
        '[master]\nrobot = "fr3"\naddress = "10.0.0.2"\ncpu = 2\ngravity = "haptwin"\n'
        '[slave]\nrobot = "fr3"\naddress = "10.0.0.3"\ncpu = 3\nhand = true\n'
        "[realtime]\nallow_no_rt = true\n"
    )
    _, lab = load_config(path)
    assert (lab.master.cpu, lab.slave.cpu) == (2, 3)
    assert (lab.master.gravity, lab.slave.gravity) == ("haptwin", "check")
    assert (lab.master.hand, lab.slave.hand) == (False, True)
    assert lab.allow_no_rt is True
    path.write_text(
        '[master]\nrobot = "fr3"\naddress = "10.0.0.2"\n[slave]\nrobot = "fr3"\n'
        'address = "10.0.0.3"\n'
    )
    assert load_config(path)[1].allow_no_rt is False  # enforced unless the file says so


@pytest.mark.parametrize(
    "extra, match",
    [
        ("[master]\ncpu = -1", "master.cpu"),
        ('[master]\ncpu = "2"', "master.cpu"),
        ("[master]\ncpu = true", "master.cpu"),
        ('[master]\ngravity = "mine"', "master.gravity"),
        ('[slave]\nhand = "yes"', "slave.hand"),
        ("[slave]\ncpu = 2\n[master]\ncpu = 2", "slave.cpu.*CPU of its own"),
        ('[realtime]\nallow_no_rt = "yes"', "realtime.allow_no_rt"),
        ("[realtime]\nenforce = false", "realtime"),
    ],
)
def test_a_bad_real_time_or_arm_key_is_refused_with_its_name(tmp_path, extra, match):
    arms = {
        "master": 'robot = "fr3"\naddress = "10.0.0.2"',
        "slave": 'robot = "fr3"\naddress = "10.0.0.3"',
    }
    tables: dict[str, list[str]] = {}
    current = None
    for line in extra.splitlines():
        if line.startswith("["):
            current = line.strip("[]")
            tables.setdefault(current, [])
        else:
            tables[current].append(line)
    text = ""
    for name in ("master", "slave"):
        text += f"[{name}]\n{arms[name]}\n" + "\n".join(tables.pop(name, [])) + "\n"
    for name, lines in tables.items():
        text += f"[{name}]\n" + "\n".join(lines) + "\n"
    path = tmp_path / "lab.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(path)
