"""A recorded trial on two FR3s over libfranka's protocol, against franky-sim.

The console's API, recorder and study tooling run in this process against the two arm
processes, as ``haptwin up --config lab.toml`` runs them.

franky-sim has no table, holes or puck: the lab's configuration registers a layout in its
free space around the peg tip at the neutral pose — no obstacles, the start hole's rim
2 cm above the peg tip, the finish hole 15 cm away along +y. A scripted hand (test only,
``control.scripted_hand``) in the master's arm process pulls the master's end effector
up out of the start hole, over, and down into the finish hole once the trial is armed;
the slave follows by the coupling, and the trial, judged on the slave's measured peg
tip, runs from armed to completed. The console's recorder writes its Parquet and
``.rrd`` as in simulation. After each trial the hand brings the peg back to the start
hole, so that a study (1 participant × 3 conditions × 1 trial, with the TLX and the
report) runs next on the same arms.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from haptwin.control.ipc.layout import TrialState
from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.arm_process import ArmProcessConfig, lab_models
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.runtime.process import ProcessConfig
from haptwin.sim.scene import SceneConfig
from haptwin.sim.world import SimConfig
from haptwin.task.layout import HoleBlockConfig, PuckConfig, TaskLayout
from tests.fci.lab_steps import confirm_until, couple, franky_lab
from tests.fci.test_fci import (
    FRANKY_SIM_LOST_S,
    NEUTRAL_Q,
    franky_sim_process,
    phases,
    wait_for,
    why,
)
from tests.helpers.arm_wraps import ArmWraps
from tests.helpers.scripted_hand import HandScript

pytestmark = pytest.mark.fci

#: Where the finish hole is from the start hole [m], slave base frame.
FINISH_OFFSET = np.array([0.0, 0.15, 0.0])
#: Height [m] of the start hole's rim above the peg tip at the neutral pose.
RIM_ABOVE_TIP = 0.02
TOKEN = "tok"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def free_space_layout(tip: np.ndarray) -> TaskLayout:
    """Holes around ``tip`` (the peg tip at the neutral pose) on a table at the base's
    height, with franky-sim's floor; the puck off the path; no obstacles."""
    height, depth = float(tip[2]) + RIM_ABOVE_TIP, 0.06
    start = (float(tip[0]), float(tip[1]))
    finish = tuple(float(v) for v in (tip + FINISH_OFFSET)[:2])
    return TaskLayout(
        start_hole=HoleBlockConfig(start, height=height, depth=depth),
        finish_hole=HoleBlockConfig(finish, height=height, depth=depth),
        puck=PuckConfig(
            start_xy=(start[0] + 0.15, start[1]), goal_xy=(finish[0] + 0.15, finish[1])
        ),
        obstacles=(),
        table_height=0.0,
        hole_clearance=0.008,
    )


def hand_path(layout: TaskLayout) -> list[list[float]]:
    """Up 3 cm above the start hole's rim, over the finish hole, 2 cm below its bottom."""
    s, f = layout.start_hole, layout.finish_hole
    travel = layout.at(s.xy, s.height + 0.03)[2]
    below = layout.at(f.xy, f.bottom_z - 0.02)[2]
    return [[*s.xy, travel], [*f.xy, travel], [*f.xy, below]]


def hand_script(layout: TaskLayout, tip: np.ndarray) -> HandScript:
    """The scripted hand of this module's master: along ``hand_path``, and after each
    trial back to the peg tip's place at the neutral pose (``home``), 2 cm below the start
    hole's rim; a firm hand (1.2 kN/m; the script's default is 600). Without the home the
    way back ended where the trial began: a hand held a few mm short of it by the arm
    (the torque condition's feedback, the master's friction) began the next trial that
    much higher, until a study's third trial began on the rim."""
    return HandScript(hand_path(layout), segment_s=3.0, stiffness=1200.0, home=tuple(tip))


#: This module's own robot addresses, so that it does not meet another fci run's robot.
TRIAL_HOSTS = ("127.0.0.13", "127.0.0.14")


@pytest.fixture(scope="module")
def trial_robot(fr3_library):
    """franky-sim serving two FR3s at ``TRIAL_HOSTS`` (as the package's ``robot``)."""
    from tests.fci.conftest import serving

    with serving(TRIAL_HOSTS) as proc:
        yield proc


@pytest.fixture(scope="module")
def lab_and_layout(trial_robot):
    lab = franky_lab(
        TRIAL_HOSTS[0],
        TRIAL_HOSTS[1],
        startup=StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=FRANKY_SIM_LOST_S),
    )
    slave = lab_models(ArmProcessConfig("slave", lab, ProcessConfig()))["slave"]
    tip = slave.ee_pose(np.array(NEUTRAL_Q))[0]
    layout = free_space_layout(tip)
    config = franky_sim_process(sim=SimConfig(scene=SceneConfig(layout=layout)))
    supervisor = LabSupervisor(config, lab, wrap=ArmWraps(hand=hand_script(layout, tip)))
    supervisor.start()
    yield supervisor, layout
    supervisor.stop()


@pytest.fixture(scope="module")
def lab_data(tmp_path_factory) -> Path:
    """The lab's one data folder (study database, recordings) for this module's consoles:
    its trial numbers continue from trial to trial, as the arm processes' do."""
    return tmp_path_factory.mktemp("lab-data")


@pytest.fixture
def app(lab_and_layout, lab_data: Path):
    """The console's app on the arm processes; its recorder stops before they do."""
    from haptwin.server.app import create_app

    app = create_app(lab_and_layout[0], TOKEN, data_dir=lab_data)
    yield app
    app.state.console.close()


def test_a_trial_on_real_arm_processes_runs_armed_to_completed_and_is_recorded(lab_and_layout, app):
    from fastapi.testclient import TestClient

    from haptwin.study.measures import stack
    from haptwin.study.trial_log import read_log

    lab, layout = lab_and_layout
    assert couple(lab, 90), why(lab)  # each start-up motion confirmed, as the console does
    with TestClient(app) as client:
        wait_back_in_start_hole(lab, layout)
        r = client.post("/api/trials", json={}, headers=AUTH)
        assert r.status_code == 201, r.text
        trial = r.json()
        assert trial["autopilot"] is False  # the lab has no simulated operator
        seen: list[str] = []

        def state() -> str:
            info = client.get(f"/api/trials/{trial['id']}", headers=AUTH).json()
            if not seen or seen[-1] != info["state"]:
                seen.append(info["state"])
            return info["state"]

        assert wait_for(lambda: state() in ("completed", "aborted"), 120, 0.05), (seen, why(lab))
        detail = client.get(f"/api/trials/{trial['id']}", headers=AUTH).json()
        assert seen[-1] == "completed", (seen, detail, why(lab))
        assert seen[0] in ("armed", "running") and "running" in seen
        finished = _finished(client, trial["id"])
    assert (finished["state"], finished["reason"]) == ("completed", "completed"), finished
    parquet, rrd = Path(finished["files"]["parquet"]), Path(finished["files"]["rrd"])
    assert parquet.stat().st_size > 0 and rrd.stat().st_size > 0
    columns, meta = read_log(parquet)
    states = columns["trial_state"]
    assert states[0] == TrialState.ARMED and states[-1] == TrialState.COMPLETED
    running = states == TrialState.RUNNING
    assert running.sum() > 100  # the path takes seconds of robot ticks
    # The trial's clock (robot time from the peg leaving the start hole) in every row.
    clock = columns["trial_clock"]
    assert np.all(np.diff(clock[running]) >= 0) and clock[-1] > 1.0, clock[-1]
    assert np.all(clock[states == TrialState.ARMED] == 0.0)
    # The slave's peg tip as the rows carry it (its own forward kinematics): out of the
    # start hole, then at the finish hole's bottom, inside its walls, when it completed.
    x_s = stack(columns, "x_s", 3)
    rim = layout.at(layout.start_hole.xy, layout.start_hole.height)[2]
    assert x_s[np.argmax(running), 2] > rim - 0.002
    bottom = layout.at(layout.finish_hole.xy, layout.finish_hole.bottom_z)
    assert np.hypot(*(x_s[-1, :2] - bottom[:2])) < layout.hole_half_width + 0.002
    assert x_s[-1, 2] < bottom[2] + 0.004
    # Fine at the holes, gross in between (the rows' fine flag from the measured tip).
    assert set(np.unique(columns["fine"][running])) == {0.0, 1.0}
    assert meta["annotation"]["lab_config"]["master"]["robot"] == "fr3"


def wait_back_in_start_hole(lab, layout: TaskLayout, timeout: float = 120.0) -> None:
    """Until the slave's peg tip is below the start hole's rim, inside its walls (the
    scripted hand brings it back after each trial) and the arms are coupled."""
    from haptwin.control.ipc.layout import field

    rim = layout.at(layout.start_hole.xy, layout.start_hole.height)

    def inside() -> bool:
        row = lab.reader().latest()
        if row is None or set(phases(lab).values()) != {"coupled"}:
            return False
        x = field(row, "x_s")
        return bool(x[2] < rim[2] and np.hypot(*(x[:2] - rim[:2])) < layout.hole_half_width)

    def where() -> str:
        row = lab.reader().latest()
        x = field(row, "x_s") if row is not None else None
        held = field(row, "x_m") if row is not None else None
        return (
            f"peg tip {x} (master's {held}), start hole rim {rim}, "
            f"half width {layout.hole_half_width}"
        )

    # the arms come back through their start-up motions when they have left coupling:
    # each waits for the console's word, as on the page
    assert confirm_until(lab, inside, timeout), (why(lab), where())


def _finished(client, trial_id: int) -> dict:
    """The console's record of the trial once the recorder finalised it (Parquet and
    Rerun written)."""
    deadline = time.monotonic() + 90
    body: dict = {}
    while time.monotonic() < deadline:
        body = client.get(f"/api/trials/{trial_id}", headers=AUTH).json()
        files = body.get("files") or {}
        if "parquet" in files and "rrd" in files:
            return body
        time.sleep(0.2)
    raise AssertionError(f"trial {trial_id} was not finalised: {body}")


TLX = {k: 50 for k in ("mental", "physical", "temporal", "performance", "effort", "frustration")}


def test_a_study_of_one_participant_in_three_conditions_runs_on_real_arm_processes(
    lab_and_layout, app
):
    """1 participant × 3 conditions × 1 trial through ``next-trial``, the TLX after each
    condition's block, and the report, as in simulation."""
    from fastapi.testclient import TestClient

    lab, layout = lab_and_layout
    with TestClient(app) as client:
        r = client.post(
            "/api/studies", headers=AUTH, json={"name": "lab", "trials_per_condition": 1}
        )
        assert r.status_code == 201, r.text
        study = r.json()
        r = client.post(
            f"/api/studies/{study['id']}/participants", headers=AUTH, json={"code": "P01"}
        )
        assert r.status_code == 201, r.text
        person = r.json()
        order = person["condition_order"]
        assert sorted(order) == ["none", "position", "torque"]
        for condition in order:
            wait_back_in_start_hole(lab, layout)
            r = client.post(f"/api/participants/{person['id']}/next-trial", headers=AUTH, json={})
            assert r.status_code == 201, r.text
            trial = r.json()
            assert (trial["status"], trial["condition"]) == ("armed", condition)
            assert client.get("/api/state", headers=AUTH).json()["condition"] == condition
            done = _study_trial_done(client, trial["id"])
            assert done["status"] == "completed", (done, why(lab))
            assert [e["to_status"] for e in done["events"]] == ["armed", "running", "completed"]
            for kind in ("parquet", "rrd"):
                got = client.get(f"/api/study-trials/{trial['id']}/files/{kind}", headers=AUTH)
                assert got.status_code == 200 and got.content, kind
            url = f"/api/participants/{person['id']}/tlx"
            assert client.get(url, headers=AUTH).json()["due"] == [condition]
            r = client.post(url, headers=AUTH, json={"condition": condition, **TLX})
            assert r.status_code == 201, r.text
        r = client.post(f"/api/studies/{study['id']}/report", headers=AUTH)
        assert r.status_code == 200, r.text
        assert r.json()["completed_trials"] == 3
        page = client.get(r.json()["url"], headers=AUTH)
        assert page.status_code == 200 and "Study report" in page.text


def _study_trial_done(client, trial_id: int, timeout: float = 150.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        t = client.get(f"/api/study-trials/{trial_id}", headers=AUTH).json()
        # its end, and its files finalised (the record follows the trial; the files after)
        if t["status"] in ("completed", "aborted") and t.get("files_status") != "pending":
            return t
        assert time.monotonic() < deadline, t
        time.sleep(0.2)


#: Picks the killed arm and the phase (``HAPTWIN_CHAOS_SEED``, as ``tests/chaos``).
CHAOS_SEED = int(os.environ.get("HAPTWIN_CHAOS_SEED", "0"))


@pytest.mark.chaos
def test_chaos_an_arm_process_killed_at_a_random_phase_of_a_study_trial_loses_nothing(
    lab_and_layout, app, lab_data
):
    """An arm process SIGKILLed while a study trial is armed or running (the arm and the
    moment from ``HAPTWIN_CHAOS_SEED``): the other arm latches its stop and holds, the
    trial ends aborted in the database with every row up to the kill in its Parquet and
    no tick missing, and after haptwin starts again on the same robots the participant's
    next attempt is armed. This module's last test: its arms are not given back."""
    import signal

    from fastapi.testclient import TestClient

    from haptwin.control.ipc.layout import field
    from haptwin.study.trial_log import read_log
    from tests.fci.test_fci import TAU_MAX, faults

    rng = np.random.default_rng([CHAOS_SEED, 30])
    victim = str(rng.choice(["master", "slave"]))
    running_s = float(rng.choice([0.0, rng.uniform(0.3, 2.5)]))  # 0: while armed
    print(f"chaos seed {CHAOS_SEED}: the {victim}'s process killed {running_s:.2f} s into it")
    lab, layout = lab_and_layout
    survivor = "slave" if victim == "master" else "master"
    with TestClient(app) as client:
        study = client.post(
            "/api/studies", headers=AUTH, json={"name": "chaos", "trials_per_condition": 1}
        ).json()
        person = client.post(
            f"/api/studies/{study['id']}/participants", headers=AUTH, json={"code": "K01"}
        ).json()
        wait_back_in_start_hole(lab, layout)
        r = client.post(f"/api/participants/{person['id']}/next-trial", headers=AUTH, json={})
        assert r.status_code == 201, r.text
        trial = r.json()
        if running_s:
            assert wait_for(
                lambda: (
                    client.get(f"/api/study-trials/{trial['id']}", headers=AUTH).json()["status"]
                    == "running"
                ),
                60,
                0.02,
            ), why(lab)
            time.sleep(running_s)
        watch = lab.reader(survivor)
        os.kill(lab.processes[victim].pid, signal.SIGKILL)
        lab.processes[victim].join(5)
        # the console records the master's ring: a killed master's last row is final
        last = lab.reader("master").latest() if victim == "master" else None
        # the other arm's watchdog latches its stop; it holds in the damped stop
        assert wait_for(lambda: "stale_packet" in faults(lab)[survivor], 2.0), why(lab)
        time.sleep(1.0)
        rows = watch.poll()
        side = "s" if survivor == "slave" else "m"
        tau = field(rows, f"tau_cmd_{side}")
        assert np.all(np.abs(tau) <= TAU_MAX + 1e-9)
        assert np.max(np.abs(np.diff(tau, axis=0))) <= 1.0 + 1e-9
        if survivor == "slave":  # nobody holds it: at rest (the master has the hand on it)
            assert np.max(np.abs(field(rows[-1], "dq_s"))) < 0.05
        done = _study_trial_done(client, trial["id"], timeout=60)
    assert done["status"] == "aborted", done
    assert [e["to_status"] for e in done["events"]][-1] == "aborted"
    assert done["reason"], done
    columns, meta = read_log(Path(done["files"]["parquet"]))
    assert meta["annotation"]["study_trial_id"] == trial["id"]
    assert set(np.unique(columns["trial_id"])) == {done["control_trial_id"]}
    np.testing.assert_array_equal(np.diff(columns["tick"]), 1)  # no tick missing
    if last is not None and field(last, "trial_id") == done["control_trial_id"]:
        assert columns["tick"][-1] == field(last, "tick")  # up to the master's last row
    else:  # the master ended the trial on its latched stop: its ending row is the last
        assert columns["trial_state"][-1] == TrialState.ABORTED
    # haptwin started again on the same robots (real arms are not restarted from the
    # console): the participant's next attempt of the same slot is armed, then aborted
    app.state.console.close()
    lab.stop()
    from haptwin.server.app import create_app

    slave = lab_models(ArmProcessConfig("slave", lab.lab, ProcessConfig()))["slave"]
    hand = hand_script(layout, slave.ee_pose(np.array(NEUTRAL_Q))[0])
    again = LabSupervisor(lab.config, lab.lab, wrap=ArmWraps(hand=hand))
    again.start()
    try:
        assert couple(again, 120), why(again)
        wait_back_in_start_hole(again, layout)
        console = create_app(again, TOKEN, data_dir=lab_data)
        try:
            with TestClient(console) as client:
                url = f"/api/participants/{person['id']}/next-trial"
                r = client.post(url, headers=AUTH, json={})
                assert r.status_code == 201, r.text
                nxt = r.json()
                assert nxt["status"] == "armed" and nxt["attempt"] == done["attempt"] + 1, nxt
                assert nxt["position"] == done["position"]
                r = client.post(
                    f"/api/study-trials/{nxt['id']}/abort", headers=AUTH, json={"reason": "over"}
                )
                assert r.status_code == 200, r.text
        finally:
            console.state.console.close()
    finally:
        again.stop()
