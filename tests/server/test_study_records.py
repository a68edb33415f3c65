"""The study database follows the trial the control process runs (batch pacing): running
when its clock starts, completed or aborted within a second of simulated time of its
end, its files pending while they are finalised and ready after; stop, abort and
next-trial see one state in between."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import TrialState, field
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app
from haptwin.study.recording import finalize_worker

pytestmark = pytest.mark.slow

TOKEN = "records-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
#: The bound [s of simulated time] between a trial's end and its end in the database.
END_LAG_S = 1.0
#: Generous polling bound [s of wall time] for anything to happen (a loaded machine
#: runs the batch simulation at a tenth of real time).
BOUND_S = 900.0


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.start()
    app = create_app(supervisor, TOKEN, data_dir=data)
    with TestClient(app) as c:
        yield c
    app.state.console.close()
    supervisor.stop()


@pytest.fixture
def person(client, request):
    name = request.node.name[-40:]
    study = client.post(
        "/api/studies", headers=AUTH, json={"name": name, "trials_per_condition": 1}
    )
    assert study.status_code == 201, study.text
    r = client.post(
        f"/api/studies/{study.json()['id']}/participants", headers=AUTH, json={"code": "P1"}
    )
    assert r.status_code == 201, r.text
    yield r.json()
    client.post("/api/trials/current/stop", headers=AUTH, json={"reason": "test over"})
    client.post("/api/reset", headers=AUTH)


@pytest.fixture
def held_finalising(monkeypatch):
    """Finalising waits until the event is set (the end must not wait for it)."""
    release = threading.Event()
    original = finalize_worker.finalize

    def held(finished, dt, replay=True):
        assert release.wait(BOUND_S)
        original(finished, dt, replay)

    monkeypatch.setattr(finalize_worker, "finalize", held)
    yield release
    release.set()


def study_trial(client, trial_id: int) -> dict:
    r = client.get(f"/api/study-trials/{trial_id}", headers=AUTH)
    assert r.status_code == 200, r.text
    return r.json()


def control(client) -> dict:
    return client.app.state.console.supervisor.send(cmd.GetTrial()).data


def sim_time(client) -> float:
    """The control process's world time [s], as its telemetry says."""
    return float(field(client.app.state.console.reader.latest(), "t"))


def telemetry_state(client) -> str:
    """The trial state in the newest telemetry row (no command to the control process)."""
    row = client.app.state.console.reader.latest()
    return TrialState(int(field(row, "trial_state"))).label


def poll(predicate, what: str, every: float = 0.02):
    deadline = time.monotonic() + BOUND_S
    while not (value := predicate()):
        assert time.monotonic() < deadline, what
        time.sleep(every)
    return value


def start(client, person) -> dict:
    r = client.post(
        f"/api/participants/{person['id']}/next-trial", headers=AUTH, json={"autopilot": True}
    )
    assert r.status_code == 201, r.text
    return r.json()


def wait_running(client, trial: dict) -> None:
    """The database says running once the control process does, within the bound."""
    assert trial["status"] == "armed" and control(client)["state"] == "armed"
    # The command's reply can come before the row of its tick: the newest row may still
    # say idle. The clock has started once a row says neither.
    poll(lambda: telemetry_state(client) not in ("idle", "armed"), "the clock starts")
    started = control(client)["started_at"]
    poll(lambda: study_trial(client, trial["id"])["status"] != "armed", "running in the db")
    seen = sim_time(client)
    now = study_trial(client, trial["id"])
    assert now["status"] == "running", now
    assert seen - started <= END_LAG_S, (seen, started)


def wait_end(client, trial: dict, state: str) -> dict:
    """The end in the database within ``END_LAG_S`` of simulated time of the control
    process's end; the trial as the database has it then."""
    poll(lambda: telemetry_state(client) not in ("armed", "running"), "the trial ends")
    info = control(client)
    assert info["state"] == state, info
    ended = poll(
        lambda: (t := study_trial(client, trial["id"]))["status"] in ("completed", "aborted") and t,
        "the end in the db",
    )
    assert sim_time(client) - info["ended_at"] <= END_LAG_S
    return ended


def test_study_record_follows_trial_from_running_to_completed_then_its_files(
    client, person, held_finalising
):
    trial = start(client, person)
    wait_running(client, trial)
    ended = wait_end(client, trial, "completed")
    # The end is in while the files are still being finalised (held here).
    assert (ended["status"], ended["reason"], ended["files_status"]) == (
        "completed",
        "completed",
        "pending",
    )
    assert "stream" in ended["files"] and ended["measures"] is None
    assert [e["to_status"] for e in ended["events"]] == ["armed", "running", "completed"]
    held_finalising.set()
    ready = poll(
        lambda: (t := study_trial(client, trial["id"]))["files_status"] != "pending" and t,
        "the files finalised",
        every=0.2,
    )
    assert ready["files_status"] == "ready" and ready["status"] == "completed"
    assert Path(ready["files"]["parquet"]).is_file() and "stream" not in ready["files"]
    assert ready["measures"]["time_s"]["all"] > 5
    assert [e["to_status"] for e in ready["events"]] == ["armed", "running", "completed"]


def test_study_record_follows_trial_an_estop_aborts_it_and_its_log_is_finalised(client, person):
    trial = start(client, person)
    wait_running(client, trial)
    assert client.post("/api/estop", headers=AUTH).status_code == 200
    ended = wait_end(client, trial, "aborted")
    assert (ended["status"], ended["reason"]) == ("aborted", "e-stop")
    ready = poll(
        lambda: (t := study_trial(client, trial["id"]))["files_status"] != "pending" and t,
        "the files finalised",
        every=0.2,
    )
    assert ready["files_status"] == "ready" and ready["reason"] == "e-stop"
    folder = Path(ready["files"]["folder"])
    assert (folder / "log.parquet").is_file()
    assert not list(folder.glob("*.partial")) and not (folder / "log.arrows").exists()
    assert client.post("/api/reset", headers=AUTH).status_code == 200


def test_study_record_follows_trial_stop_abort_and_next_trial_agree_after_its_end(client, person):
    """The recorder's report of the end is held back: the routes still see the end the
    control process reports, and an abort keeps a completed trial completed."""
    console = client.app.state.console
    release = threading.Event()
    report = console.recorder.on_ended

    def held(finished):
        release.wait(BOUND_S)
        report(finished)

    console.recorder.on_ended = held
    try:
        trial = start(client, person)
        poll(lambda: telemetry_state(client) == "completed", "the trial completes", every=0.2)
        assert study_trial(client, trial["id"])["status"] in ("armed", "running")  # held
        stop = client.post("/api/trials/current/stop", headers=AUTH, json={"reason": "late"})
        assert stop.status_code == 409 and "no trial is running" in stop.json()["detail"]
        r = client.post(
            f"/api/study-trials/{trial['id']}/abort",
            headers=AUTH,
            json={"reason": "experimenter unstuck it"},
        )
        assert r.status_code == 200, r.text
        assert (r.json()["status"], r.json()["reason"]) == ("completed", "completed")
        nxt = start(client, person)  # the next slot, not "stop it first"
        assert nxt["position"] == trial["position"] + 1 and nxt["attempt"] == 1
    finally:
        console.recorder.on_ended = report
        release.set()
    r = client.post(f"/api/study-trials/{nxt['id']}/abort", headers=AUTH, json={"reason": "done"})
    assert r.status_code == 200 and r.json()["status"] == "aborted", r.text
    ready = poll(
        lambda: (t := study_trial(client, trial["id"]))["files_status"] == "ready" and t,
        "the held trial's files",
        every=0.2,
    )
    assert (ready["status"], ready["reason"]) == ("completed", "completed")
    assert ready["measures"]["time_s"]["all"] > 5
    assert [e["to_status"] for e in ready["events"]] == ["armed", "running", "completed"]
