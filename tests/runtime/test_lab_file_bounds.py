"""Lab file bounds that protect the person (issues 29 and 30): the master cap stays within
ISO/TS 15066's hand limit, the neutral pose within each named robot's own joint limits,
and NaN or inf is "not a finite number". A refused file starts nothing."""

import math

import pytest

from haptwin.control.arm.safety import JOINT_MARGIN
from haptwin.control.laws.master_cap import FORCE_MAX_N, TAU_MAX_BOUND, MasterCap
from haptwin.control.limits import JOINT_POSITION_LIMITS
from haptwin.errors import ConfigError
from haptwin.runtime.config_file import load_config

ARMS = '[master]\nrobot = "{m}"\naddress = "a"\n[slave]\nrobot = "{s}"\naddress = "b"\n'
#: A pose inside both robots' limits (the lab test's own).
NEUTRAL = [0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785]


def load(tmp_path, text: str):
    path = tmp_path / "lab.toml"
    path.write_text(text)
    return load_config(path)


def refusal(tmp_path, text: str) -> str:
    with pytest.raises(ConfigError) as refused:
        load(tmp_path, text)
    return str(refused.value)


def test_lab_file_bound_the_tau_bound_is_the_default_cap_at_140_newtons():
    # 20 N·m at 40 N is 70 N·m at 140 N; 5 N·m is 17.5 N·m, over Franka's 12 N·m wrist limit.
    assert FORCE_MAX_N.high == 140.0
    assert TAU_MAX_BOUND == (70.0, 70.0, 70.0, 70.0, 12.0, 12.0, 12.0)


@pytest.mark.parametrize(
    "cap, message",
    [
        ("force_max = 1e6", "force_max: must be a number in (0, 140] N (ISO/TS 15066"),
        ("force_max = 140.5", "force_max: must be a number in (0, 140] N"),
        ("force_max = 0", "force_max: must be a number in (0, 140] N"),
        ("force_max = true", "force_max: must be a number in (0, 140] N"),
        ("force_max = nan", "force_max: must be a finite number in (0, 140] N"),
        ("force_max = inf", "force_max: must be a finite number in (0, 140] N"),
        ("tau_max = [87, 87, 87, 87, 12, 12, 12]", "tau_max: must be an array of 7 numbers"),
        ("tau_max = [70, 70, 70, 70, 12, 12, 12.5]", "element 6 is 12.5"),
        ("tau_max = [70, 70, 70, 70, 12, 12, nan]", "element 6 is nan: must be a finite number"),
    ],
)
def test_lab_file_bound_refuses_a_master_cap_that_would_not_protect_the_hand(
    tmp_path, cap, message
):
    text = ARMS.format(m="fr3", s="fr3") + f"[coupling.master_cap]\n{cap}\n"
    refused = refusal(tmp_path, text)
    assert refused.startswith("coupling.master_cap.") and message in refused, refused


def test_lab_file_bound_accepts_the_bounds_themselves(tmp_path):
    text = ARMS.format(m="fr3", s="fr3") + (
        f"[coupling.master_cap]\nforce_max = 140\ntau_max = {list(TAU_MAX_BOUND)}\n"
    )
    cap = load(tmp_path, text)[0].coupling.master_cap
    assert cap == MasterCap(tau_max=TAU_MAX_BOUND, force_max=140.0)


def test_lab_file_bound_the_cap_type_refuses_what_the_file_refuses():
    with pytest.raises(ConfigError, match=r"force_max: must lie in \(0, 140\] N"):
        MasterCap(force_max=140.5)
    with pytest.raises(ConfigError, match="force_max: must be a finite number"):
        MasterCap(force_max=math.nan)
    with pytest.raises(ConfigError, match="joint 1's 87 N·m is over 70 N·m"):
        MasterCap(tau_max=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0))


def pose(joint: int, value: float) -> list[float]:
    q = list(NEUTRAL)
    q[joint] = value
    return q


@pytest.mark.parametrize(
    "master, slave, q, message",
    [
        # FR3's joint 4 is about [-3.04, -0.15]: +4.5 passed the old [-3.2, 4.6] for all.
        ("fr3", "fr3", pose(3, 4.5), "for the master (fr3): joint 4 at 4.5000 rad is past"),
        # FR3's joint 6 starts at 0.5445, the Panda's at -0.0175: 0.3 suits the Panda only.
        ("fr3", "panda", pose(5, 0.3), "for the master (fr3): joint 6 at 0.3000"),
        ("panda", "fr3", pose(5, 0.3), "for the slave (fr3): joint 6 at 0.3000"),
        # The Panda's joint 6 ends at 3.7525, the FR3's at 4.5169.
        ("fr3", "panda", pose(5, 4.0), "for the slave (panda): joint 6 at 4.0000"),
        # Within the limit but inside the margin the arm process keeps from it.
        ("fr3", "fr3", pose(0, 2.7437 - JOINT_MARGIN / 2), "within 0.050 rad of the FR3's"),
    ],
)
def test_lab_file_bound_refuses_a_neutral_pose_outside_the_named_robots_limits(
    tmp_path, master, slave, q, message
):
    text = ARMS.format(m=master, s=slave) + f"[startup]\nneutral_q = {q}\n"
    refused = refusal(tmp_path, text)
    assert refused.startswith("startup.neutral_q: ") and message in refused, refused


def test_lab_file_bound_takes_a_neutral_pose_inside_each_robots_limits(tmp_path):
    for master, slave in (("fr3", "panda"), ("panda", "panda"), ("fr3", "fr3")):
        text = ARMS.format(m=master, s=slave) + f"[startup]\nneutral_q = {NEUTRAL}\n"
        assert load(tmp_path, text)[1].startup.neutral_q == tuple(NEUTRAL)
    # Panda's joint 6 may stand at 0.3 rad, where the FR3's cannot.
    assert (
        JOINT_POSITION_LIMITS["panda"][0][5] + JOINT_MARGIN
        < 0.3
        < JOINT_POSITION_LIMITS["fr3"][0][5]
    )
    text = ARMS.format(m="panda", s="panda") + f"[startup]\nneutral_q = {pose(5, 0.3)}\n"
    assert load(tmp_path, text)[1].startup.neutral_q[5] == 0.3


@pytest.mark.parametrize(
    "text, message",
    [
        ("[limits]\nwatchdog_s = nan\n", "limits.watchdog_s: must be a finite number in (0, 0.1]"),
        ("[layout]\ntable_height = nan\n", "layout.table_height: must be a finite number, got"),
        ("[coupling]\nweights = { real = inf }\n", "weights.real: must be a finite number in"),
        (
            "[coupling.slave]\nkp = [nan, 1, 1, 1, 1, 1, 1]\n",
            "element 0 is nan: must be a finite number",
        ),
    ],
)
def test_lab_file_bound_nan_and_inf_are_not_finite_numbers(tmp_path, text, message):
    refused = refusal(tmp_path, text)
    assert message in refused and "[-inf, inf]" not in refused, refused
