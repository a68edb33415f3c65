"""Strict inputs at the console's API (issue 30): a value of the wrong JSON type, an id
beyond SQLite's range and overlapping obstacles are refused with a reason in one shape,
and the arms, the task and the study database stay as they were."""

import sys
import time

import pytest
from fastapi.testclient import TestClient

from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app

TOKEN = "strict-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
TOO_BIG = 2**63  # one past SQLite's largest integer
HUGE = 2**64


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    supervisor.start()
    app = create_app(supervisor, TOKEN, data_dir=tmp_path_factory.mktemp("data"))
    with TestClient(app) as c:
        deadline = time.monotonic() + 60  # a loaded machine: the first row may take a while
        while c.get("/api/state", headers=AUTH).status_code == 503:
            assert time.monotonic() < deadline, "no telemetry from the control process"
            time.sleep(0.05)
        yield c
    app.state.console.close()
    supervisor.stop()


def state(client, wait=0.3):
    time.sleep(wait)
    return client.get("/api/state", headers=AUTH).json()


def world(client) -> dict:
    """What a refused request must leave as it was."""
    s = state(client)
    return {
        "weights": s["weights"],
        "fixture": s["fixture"],
        "autopilot": s["autopilot"],
        "layout_version": s["layout_version"],
        "obstacles": client.get("/api/obstacles", headers=AUTH).json(),
        "studies": client.get("/api/studies", headers=AUTH).json(),
    }


def is_refusal(r, status: int) -> dict:
    """The one shape of every refusal: ``detail`` a sentence; a 422 of an invalid request
    adds ``errors`` (loc, msg, type), a latched stop ``latched``."""
    assert r.status_code == status, r.text
    body = r.json()
    assert isinstance(body["detail"], str) and body["detail"], body
    assert set(body) <= {"detail", "errors", "latched"}, body
    return body


@pytest.mark.parametrize(
    "method, path, body, field, kind",
    [
        ("put", "/api/hand", {"x": 0.5, "y": -0.3, "z": False}, "z", "float_type"),
        ("put", "/api/weights", {"real": 1.0, "virtual": False}, "virtual", "float_type"),
        ("put", "/api/fixture", {"gain": False, "distance": 0.07}, "gain", "float_type"),
        ("put", "/api/autopilot", {"on": 0}, "on", "bool_type"),
        ("put", "/api/autopilot", {"on": "true"}, "on", "bool_type"),
        ("post", "/api/obstacles", {"name": "p", "x": "0.6", "y": 0.0}, "x", "float_type"),
        ("put", "/api/obstacles/obstacle_1", {"x": "0.6", "y": -0.06}, "x", "float_type"),
        ("put", "/api/link", {"delay_ms": True}, "delay_ms", "float_type"),
        ("post", "/api/trials", {"participant_seed": True}, "participant_seed", "int_type"),
        ("post", "/api/trials", {"autopilot": 1}, "autopilot", "bool_type"),
        ("post", "/api/studies", {"name": "s", "trials_per_condition": 2.0}, "", "int_type"),
        ("post", "/api/studies", {"name": "s", "seed": True}, "seed", "int_type"),
    ],
)
def test_strict_inputs_refuse_a_bool_or_a_string_as_a_number(
    client, method, path, body, field, kind
):
    client.put("/api/autopilot", json={"on": False}, headers=AUTH)
    before = world(client)
    x_before = state(client)["master"]["x"]
    refused = is_refusal(getattr(client, method)(path, json=body, headers=AUTH), 422)
    error = refused["errors"][0]
    assert error["type"] == kind and error["loc"][0] == "body"
    assert field in error["loc"][-1] and field in refused["detail"]
    assert world(client) == before
    x_after = state(client)["master"]["x"]
    assert max(abs(a - b) for a, b in zip(x_after, x_before, strict=True)) < 0.005


def test_strict_inputs_still_take_an_integer_for_a_float(client):
    before = state(client)["weights"]
    try:
        r = client.put("/api/weights", json={"real": 1, "virtual": 0}, headers=AUTH)
        assert r.status_code == 200, r.text
        deadline = time.monotonic() + 30  # the weights ramp at 2 /s of the loop's clock
        while state(client, 0.1)["weights"] != {"real": 1.0, "virtual": 0.0}:
            assert time.monotonic() < deadline
    finally:
        client.put("/api/weights", json=before, headers=AUTH)
        deadline = time.monotonic() + 30
        while state(client, 0.1)["weights"] != before:
            assert time.monotonic() < deadline


ID_ROUTES = [
    ("get", "/api/studies/{id}", None),
    ("get", "/api/studies/{id}/participants", None),
    ("post", "/api/studies/{id}/participants", {"code": "P9"}),
    ("get", "/api/studies/{id}/trials", None),
    ("post", "/api/studies/{id}/report", None),
    ("get", "/api/study-trials/{id}", None),
    ("post", "/api/study-trials/{id}/abort", {"reason": "r"}),
    ("get", "/api/study-trials/{id}/files/parquet", None),
    ("post", "/api/participants/{id}/next-trial", {}),
    ("get", "/api/participants/{id}/tlx", None),
    ("get", "/api/trials/{id}", None),
    ("get", "/reports/{id}/report.html", None),
]


@pytest.mark.parametrize("method, path, body", ID_ROUTES, ids=[f"{m} {p}" for m, p, _ in ID_ROUTES])
def test_strict_inputs_bound_path_ids_to_sqlites_range(client, method, path, body):
    before = world(client)
    for bad in (TOO_BIG, HUGE, 0, -1):
        r = getattr(client, method)(
            path.format(id=bad), headers=AUTH, **({"json": body} if body is not None else {})
        )
        refused = is_refusal(r, 422)
        assert refused["errors"][0]["loc"][0] == "path", refused
    # The largest id SQLite holds is a fair question: no such row.
    r = getattr(client, method)(
        path.format(id=TOO_BIG - 1), headers=AUTH, **({"json": body} if body is not None else {})
    )
    assert r.status_code == 404, r.text
    assert world(client) == before


def test_strict_inputs_bound_the_participant_filter_too(client):
    study = client.post("/api/studies", headers=AUTH, json={"name": "filter"}).json()
    r = client.get(f"/api/studies/{study['id']}/trials?participant={TOO_BIG}", headers=AUTH)
    assert is_refusal(r, 422)["errors"][0]["loc"] == ["query", "participant"]


def test_strict_inputs_every_refusal_has_one_shape(client):
    # An invalid body, an unknown row, a refused command, a route that is not there.
    is_refusal(client.put("/api/weights", json={"real": 7, "virtual": 1}, headers=AUTH), 422)
    is_refusal(client.get("/api/studies/999999", headers=AUTH), 404)
    is_refusal(client.put("/api/hand", json={"x": 2.0, "y": 0.0, "z": 0.0}, headers=AUTH), 422)
    is_refusal(client.get("/web/nothing.js"), 404)
    # Names no file can have: a 404 like any other missing file, not a 500.
    for name in ("%00.js", "a" * 5000):
        is_refusal(client.get(f"/web/{name}"), 404)
        is_refusal(client.get(f"/reports/1/{name}", headers=AUTH), 404)
    is_refusal(client.get("/api/nothing", headers=AUTH), 404)
    is_refusal(client.get("/api/health"), 401)
    # A method the path does not serve: Allow names every method it does (two routes).
    wrong = client.request("OPTIONS", "/api/obstacles/obstacle_1", headers=AUTH)
    is_refusal(wrong, 405)
    assert wrong.headers["allow"] == "DELETE, PUT"
    # A latched stop: the same shape, with what latched.
    assert client.post("/api/estop", headers=AUTH).status_code == 200
    try:
        latched = is_refusal(client.put("/api/autopilot", json={"on": True}, headers=AUTH), 409)
        assert latched["latched"] == ["estop"]
    finally:
        client.post("/api/reset", headers=AUTH)


def test_strict_inputs_every_route_documents_its_refusals_in_the_one_shape(client):
    spec = client.get("/openapi.json").json()
    assert "HTTPValidationError" not in spec["components"]["schemas"]
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            codes = operation["responses"]
            if path.startswith("/api/"):
                assert {"401", "413"} <= set(codes), (method, path)
            if "{" in path or "requestBody" in operation:
                assert "422" in codes, (method, path)
            for code, response in codes.items():
                json_schema = response.get("content", {}).get("application/json", {})
                if code >= "400" and json_schema:
                    assert json_schema["schema"] == {"$ref": "#/components/schemas/Refusal"}


def test_strict_inputs_an_unknown_study_is_404_before_the_analysis_is_imported(client, monkeypatch):
    # With the analysis stack unimportable, an unknown study still gets its 404 at once:
    # the check comes first. A study that exists reaches the import (and fails here).
    monkeypatch.setitem(sys.modules, "haptwin.study.analysis.report", None)
    is_refusal(client.post("/api/studies/424242/report", headers=AUTH), 404)
    known = client.post("/api/studies", headers=AUTH, json={"name": "report"}).json()
    with pytest.raises(ImportError):
        client.post(f"/api/studies/{known['id']}/report", headers=AUTH)


# -- overlapping obstacles: the API, the 3D view's drag and the file share one check --------


def test_overlapping_obstacles_are_refused_by_the_api_with_the_reason(client):
    before = world(client)
    # obstacle_2 stands at (0.56, 0.06), radius 0.02: a disc of 0.02 m 0.03 m from its
    # axis needs 0.04 m, so it overlaps; the refusal names the obstacle and both figures.
    r = client.post("/api/obstacles", headers=AUTH, json={"name": "post", "x": 0.59, "y": 0.06})
    detail = is_refusal(r, 422)["detail"]
    assert "obstacles.post: overlaps the obstacle obstacle_2" in detail, detail
    assert "0.030 m apart" in detail and "need 0.040 m" in detail
    # Moving one onto another is refused too.
    r = client.put("/api/obstacles/obstacle_3", headers=AUTH, json={"x": 0.55, "y": 0.04})
    detail = is_refusal(r, 422)["detail"]
    assert "obstacles.obstacle_3: overlaps the obstacle obstacle_2" in detail, detail
    assert world(client) == before
    # Touching is not overlapping: a disc 0.04 m away stands ...
    r = client.post("/api/obstacles", headers=AUTH, json={"name": "post", "x": 0.60, "y": 0.06})
    assert r.status_code == 201, r.text
    try:
        # ... and growing it over its neighbour is refused, the post left as it was.
        touching = world(client)
        r = client.put(
            "/api/obstacles/post", headers=AUTH, json={"x": 0.60, "y": 0.06, "radius": 0.03}
        )
        assert "overlaps the obstacle obstacle_2" in is_refusal(r, 422)["detail"]
        assert world(client) == touching
    finally:
        assert client.delete("/api/obstacles/post", headers=AUTH).status_code == 200


def test_overlapping_obstacles_are_refused_by_the_3d_views_drag(client):
    console = client.app.state.console
    before = world(client)
    reason = console.move_obstacle("obstacle_3", 0.55, 0.04)  # a drag onto obstacle_2
    assert reason is not None and "overlaps the obstacle obstacle_2" in reason, reason
    assert world(client) == before
