"""One trial number: a study trial's database id is the number the control process arms
it under, so the database row, the recorder's folder and metadata, every telemetry row
and the page carry the same one; the console's own trials draw from the same sequence
and never collide with a study trial's."""

import re
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app
from haptwin.study.trial_log import read_log

TOKEN = "number-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.start()
    app = create_app(supervisor, TOKEN, data_dir=data)
    with TestClient(app) as c:
        c.console = app.state.console
        yield c
    app.state.console.close()
    supervisor.stop()


def wait_status(client, trial_id, statuses, timeout=600):
    deadline = time.monotonic() + timeout
    while True:
        t = client.get(f"/api/study-trials/{trial_id}", headers=AUTH).json()
        if t["status"] in statuses and t["files_status"] != "pending":  # ended, files done
            return t
        assert time.monotonic() < deadline, (t["status"], t["files_status"], t["reason"])
        time.sleep(0.2)


def page_number(client, expected: int, timeout: float = 30.0) -> int:
    """The trial number the console's state shows, once telemetry caught up with the
    start (or the last one seen when it did not)."""
    deadline = time.monotonic() + timeout
    while True:
        shown = client.get("/api/state", headers=AUTH).json()["trial_id"]
        if shown == expected or time.monotonic() > deadline:
            return shown
        time.sleep(0.05)


def recorded(client, trial_id: int):
    finished = client.console.recorder.wait_finished(trial_id, timeout=120)
    columns, meta = read_log(Path(finished.files["parquet"]))
    return finished, columns, meta


def test_a_study_trial_has_one_number_from_the_database_to_the_page(client):
    study = client.post(
        "/api/studies", headers=AUTH, json={"name": "numbers", "trials_per_condition": 1}
    ).json()
    person = client.post(
        f"/api/studies/{study['id']}/participants", headers=AUTH, json={"code": "P01"}
    ).json()
    planned = [
        t["id"] for t in client.get(f"/api/studies/{study['id']}/trials", headers=AUTH).json()
    ]
    assert len(planned) == 3

    # A console trial first: it takes the next number of the same sequence, so it is none
    # of the study's (the control process's own count would have made it trial 1).
    free = client.post("/api/trials", headers=AUTH, json={"autopilot": True}).json()
    assert free["id"] not in planned and free["id"] > max(planned)
    assert page_number(client, free["id"]) == free["id"]
    client.post("/api/trials/current/stop", headers=AUTH, json={"reason": "next"})
    finished, columns, meta = recorded(client, free["id"])
    assert meta["trial_id"] == free["id"] and set(columns["trial_id"].tolist()) == {free["id"]}

    r = client.post(
        f"/api/participants/{person['id']}/next-trial",
        headers=AUTH,
        json={"autopilot": True, "max_time_s": 1.0},
    )
    assert r.status_code == 201, r.text
    trial = r.json()
    number = trial["id"]
    assert number == planned[0] and trial["control_trial_id"] == number
    # The page: the telemetry's number and the stream's trial record.
    assert page_number(client, number) == number
    with client.websocket_connect(f"/api/stream?token={TOKEN}") as ws:
        message = ws.receive_json()
    assert message["trial_id"] == number
    assert message["trial"]["id"] == message["trial"]["study"]["trial_id"] == number

    done = wait_status(client, number, {"completed", "aborted"})
    finished, columns, meta = recorded(client, number)
    assert f"trial{number:04d}" in finished.folder.name
    assert meta["trial_id"] == meta["annotation"]["study_trial_id"] == number
    assert set(columns["trial_id"].tolist()) == {number}  # every telemetry row
    assert Path(done["files"]["parquet"]) == Path(finished.files["parquet"])


def test_a_number_that_has_run_is_refused_by_the_control_process(client):
    from haptwin.control.ipc import commands as cmd
    from haptwin.errors import HaptwinError

    current = client.console.supervisor.send(cmd.GetTrial()).data["trial_id"]
    with pytest.raises(HaptwinError, match="has run already"):
        client.console.supervisor.send(cmd.StartTrial(trial_id=current))
    assert client.get("/api/state", headers=AUTH).json()["trial_id"] == current


def test_a_console_trial_is_named_like_a_headless_one_and_its_folder_is_served(client):
    assert client.put("/api/condition", headers=AUTH, json={"condition": "torque"}).is_success
    started = client.post(
        "/api/trials", headers=AUTH, json={"autopilot": True, "participant_seed": 7}
    ).json()
    number = started["id"]
    time.sleep(1.0)
    client.post("/api/trials/current/stop", headers=AUTH, json={"reason": "enough"})
    finished, _, _ = recorded(client, number)
    # time, condition, world seed, operator seed (as cli.trial names its folders), then
    # the trial's number and a random part.
    assert re.fullmatch(
        rf"\d{{8}}-\d{{6}}-torque-s0-p7-trial{number:04d}-[0-9a-f]{{12}}", finished.folder.name
    ), finished.folder.name
    out = client.get(f"/api/trials/{number}", headers=AUTH).json()
    assert out["folder"] == str(finished.folder)
    assert set(out["measures"]["time_s"]) == {"all", "fine", "gross"}
    listing = client.get(f"/api/trials/{number}/folder", headers=AUTH)
    assert listing.status_code == 200 and str(finished.folder) in listing.text
    parquet = Path(finished.files["parquet"])
    assert f'href="/api/trials/{number}/folder/{parquet.name}"' in listing.text
    got = client.get(f"/api/trials/{number}/folder/{parquet.name}", headers=AUTH)
    assert got.status_code == 200 and got.content == parquet.read_bytes()
    for name in ("nothing.bin", "..%2Fhaptwin-study.sqlite"):
        assert client.get(f"/api/trials/{number}/folder/{name}", headers=AUTH).status_code == 404
    assert client.get(f"/api/trials/{number}/folder").status_code == 401
    assert client.get("/api/trials/999999/folder", headers=AUTH).status_code == 404
