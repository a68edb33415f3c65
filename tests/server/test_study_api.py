"""The console's study routes against a real control process (batch pacing) with a
study database, the recorder and the report."""

import time

import pytest
from fastapi.testclient import TestClient

from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app

TOKEN = "study-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
TLX = {k: 50 for k in ("mental", "physical", "temporal", "performance", "effort", "frustration")}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.start()
    app = create_app(supervisor, TOKEN, data_dir=data)
    with TestClient(app) as c:
        c.data_dir = data
        yield c
    app.state.console.close()
    supervisor.stop()


@pytest.fixture(scope="module")
def study(client):
    r = client.post("/api/studies", headers=AUTH, json={"name": "api", "trials_per_condition": 1})
    assert r.status_code == 201, r.text
    return r.json()


@pytest.fixture(scope="module")
def person(client, study):
    r = client.post(
        f"/api/studies/{study['id']}/participants", headers=AUTH, json={"code": "P01", "age": 30}
    )
    assert r.status_code == 201, r.text
    return r.json()


def wait_status(client, trial_id, statuses, timeout=600):
    deadline = time.monotonic() + timeout
    while True:
        t = client.get(f"/api/study-trials/{trial_id}", headers=AUTH).json()
        if t["status"] in statuses and t["files_status"] != "pending":  # ended, files done
            return t
        assert time.monotonic() < deadline, (t["status"], t["files_status"], t["reason"])
        time.sleep(0.2)


@pytest.mark.parametrize(
    "path, body",
    [
        ("/api/studies", {"name": ""}),
        ("/api/studies", {"name": "x", "trials_per_condition": 0}),
        ("/api/studies", {"name": "x", "seed": -1}),
        ("/api/studies", {"name": "x", "colour": "red"}),
        ("/api/studies/1/participants", {"code": "P 1"}),
        ("/api/studies/1/participants", {"code": "P2", "handedness": "both"}),
        ("/api/studies/1/participants", {"code": "P2", "age": 400}),
    ],
)
def test_bad_requests_are_refused_and_change_nothing(client, study, person, path, body):
    before = (
        client.get("/api/studies", headers=AUTH).json(),
        client.get(f"/api/studies/{study['id']}/participants", headers=AUTH).json(),
    )
    assert client.post(path, headers=AUTH, json=body).status_code == 422
    after = (
        client.get("/api/studies", headers=AUTH).json(),
        client.get(f"/api/studies/{study['id']}/participants", headers=AUTH).json(),
    )
    assert after == before


def test_the_study_routes_need_the_token(client, study):
    assert client.get("/api/studies").status_code == 401
    assert client.post("/api/participants/1/next-trial", json={}).status_code == 401
    assert client.get("/api/study-trials/1/files/parquet").status_code == 401
    assert client.get(f"/reports/{study['id']}/report.html").status_code == 401


def test_unknown_ids_are_404(client):
    assert client.get("/api/studies/99", headers=AUTH).status_code == 404
    assert client.post("/api/participants/99/next-trial", headers=AUTH, json={}).status_code == 404
    assert client.get("/api/study-trials/99", headers=AUTH).status_code == 404


def test_a_study_trial_runs_is_recorded_and_then_its_tlx_is_due(client, study, person):
    r = client.post(
        f"/api/participants/{person['id']}/next-trial", headers=AUTH, json={"autopilot": True}
    )
    assert r.status_code == 201, r.text
    trial = r.json()
    assert trial["status"] == "armed" and trial["condition"] == person["condition_order"][0]
    state = client.get("/api/state", headers=AUTH).json()
    assert state["condition"] == trial["condition"]
    # A second start while it runs is refused, and the next slot stays pending.
    again = client.post(f"/api/participants/{person['id']}/next-trial", headers=AUTH, json={})
    assert again.status_code == 409 and "stop it first" in again.json()["detail"]
    # The design holds while it runs: condition, weights, fixture and obstacles.
    other = next(c for c in ("none", "position", "torque") if c != trial["condition"])
    obstacles = client.get("/api/obstacles", headers=AUTH).json()
    for method, path, body in (
        ("put", "/api/condition", {"condition": other}),
        ("put", "/api/weights", {"real": 0.5, "virtual": 0.5}),
        ("put", "/api/fixture", {"gain": 1.0, "distance": 0.05}),
        ("put", "/api/obstacles/obstacle_1", {"x": 0.66, "y": -0.02}),
        ("post", "/api/obstacles", {"name": "extra", "x": 0.4, "y": 0.1}),
        ("delete", "/api/obstacles/obstacle_1", None),
    ):
        r = client.request(method, path, json=body, headers=AUTH)
        assert r.status_code == 409 and "study's design" in r.json()["detail"], (path, r.text)
    console = client.app.state.console
    assert "study's design" in console.move_obstacle("obstacle_1", 0.66, -0.02)  # the 3D drag
    assert client.get("/api/obstacles", headers=AUTH).json() == obstacles
    assert client.get("/api/state", headers=AUTH).json()["condition"] == trial["condition"]
    done = wait_status(client, trial["id"], {"completed", "aborted"})
    assert done["status"] == "completed", done
    # Once it has ended, the console may change them again.
    r = client.put("/api/condition", json={"condition": trial["condition"]}, headers=AUTH)
    assert r.status_code == 200, r.text
    assert [e["to_status"] for e in done["events"]] == ["armed", "running", "completed"]
    assert done["measures"]["time_s"]["all"] > 5
    download = client.get(f"/api/study-trials/{trial['id']}/files/parquet", headers=AUTH)
    assert download.status_code == 200 and download.content[:4] == b"PAR1"
    assert client.get(f"/api/study-trials/{trial['id']}/files/rrd", headers=AUTH).status_code == 200
    assert client.get(f"/api/study-trials/{trial['id']}/files/exe", headers=AUTH).status_code == 404
    tlx = client.get(f"/api/participants/{person['id']}/tlx", headers=AUTH).json()
    assert tlx["due"] == [trial["condition"]] and len(tlx["subscales"]) == 6


def test_next_trial_is_refused_while_a_stop_is_latched(client, study, person):
    before = client.get(f"/api/studies/{study['id']}/trials", headers=AUTH).json()
    condition = client.get("/api/state", headers=AUTH).json()["condition"]
    assert client.post("/api/estop", headers=AUTH).status_code == 200
    r = client.post(f"/api/participants/{person['id']}/next-trial", headers=AUTH, json={})
    assert r.status_code == 409, r.text
    assert r.json()["latched"] == ["estop"] and "reset first" in r.json()["detail"]
    # Nothing changed: no trial armed, the condition as it was, the stop still latched.
    assert client.get(f"/api/studies/{study['id']}/trials", headers=AUTH).json() == before
    state = client.get("/api/state", headers=AUTH).json()
    assert state["condition"] == condition and "estop" in state["faults"]["master"]
    assert client.post("/api/reset", headers=AUTH).status_code == 200


def test_tlx_is_validated_and_stored(client, person):
    url = f"/api/participants/{person['id']}/tlx"
    condition = person["condition_order"][0]
    for bad in ({**TLX, "effort": 52}, {**TLX, "effort": 105}, {"mental": 5}):
        assert (
            client.post(url, headers=AUTH, json={"condition": condition, **bad}).status_code == 422
        )
    assert client.get(url, headers=AUTH).json()["answered"] == []
    r = client.post(url, headers=AUTH, json={"condition": condition, **TLX, "effort": 80})
    assert r.status_code == 201 and r.json()["raw"] == pytest.approx((50 * 5 + 80) / 6)
    assert client.get(url, headers=AUTH).json()["due"] == []


def test_a_pending_trial_is_skipped_only_with_a_reason(client, study, person):
    trials = client.get(f"/api/studies/{study['id']}/trials", headers=AUTH).json()
    pending = next(t for t in trials if t["status"] == "pending")
    url = f"/api/study-trials/{pending['id']}/abort"
    assert client.post(url, headers=AUTH, json={"reason": ""}).status_code == 422
    assert (
        client.get(f"/api/study-trials/{pending['id']}", headers=AUTH).json()["status"] == "pending"
    )
    r = client.post(url, headers=AUTH, json={"reason": "sensor check"})
    assert r.status_code == 200 and r.json()["status"] == "aborted"


def test_the_report_is_made_and_served(client, study):
    r = client.post(f"/api/studies/{study['id']}/report", headers=AUTH)
    assert r.status_code == 200 and r.json()["completed_trials"] == 1
    page = client.get(r.json()["url"], headers=AUTH)
    assert page.status_code == 200 and "Study report" in page.text
    assert (
        client.get(f"/reports/{study['id']}/fig7_torque_error.png", headers=AUTH).status_code == 200
    )
    assert client.get(f"/reports/{study['id']}/../../x", headers=AUTH).status_code == 404


def test_next_trial_runs_only_the_slot_the_experimenter_confirmed(client, study):
    r = client.post(f"/api/studies/{study['id']}/participants", headers=AUTH, json={"code": "C01"})
    person = r.json()
    path = f"/api/participants/{person['id']}/next-trial"
    before = client.get(
        f"/api/studies/{study['id']}/trials?participant={person['id']}", headers=AUTH
    )
    # Its next trial is slot 0 (#1): a start confirmed for #2 is refused and starts nothing.
    r = client.post(path, headers=AUTH, json={"position": 1})
    assert r.status_code == 409
    detail = r.json()["detail"]
    assert f"next trial is now #1 · {person['condition_order'][0]}, not #2" in detail
    assert client.post(path, headers=AUTH, json={"position": -1}).status_code == 422
    after = client.get(
        f"/api/studies/{study['id']}/trials?participant={person['id']}", headers=AUTH
    )
    assert after.json() == before.json()
    assert {t["status"] for t in after.json()} == {"pending"}
