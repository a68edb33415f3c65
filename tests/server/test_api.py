"""The console's REST API and stream against a real control process."""

import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app

TOKEN = "test-token-123"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def client():
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    supervisor.start()
    with TestClient(create_app(supervisor, TOKEN)) as c:
        yield c
    supervisor.stop()


def settle(client, seconds=0.3):
    time.sleep(seconds)
    return client.get("/api/state", headers=AUTH).json()


ROUTES = [
    ("get", "/api/health", None),
    ("get", "/api/state", None),
    ("put", "/api/condition", {"condition": "none"}),
    ("put", "/api/weights", {"real": 1, "virtual": 1}),
    ("put", "/api/fixture", {"gain": 4, "distance": 0.07}),
    ("get", "/api/link", None),
    ("put", "/api/link", {"delay_ms": 50}),
    ("post", "/api/link/outage", {"seconds": 1}),
    ("get", "/api/obstacles", None),
    ("post", "/api/obstacles", {"name": "x", "x": 0.4, "y": 0.1}),
    ("put", "/api/obstacles/obstacle_1", {"x": 0.66, "y": -0.02}),
    ("delete", "/api/obstacles/obstacle_1", None),
    ("post", "/api/trials", {}),
    ("post", "/api/trials/current/stop", None),
    ("get", "/api/trials", None),
    ("get", "/api/trials/1", None),
    ("post", "/api/estop", None),
    ("post", "/api/reset", None),
    ("post", "/api/confirm/approach", None),
    ("put", "/api/autopilot", {"on": False}),
    ("put", "/api/hand", {"x": 0.5, "y": -0.3, "z": 0.0}),
    ("get", "/api/participant", None),
]


@pytest.mark.parametrize("method, path, body", ROUTES, ids=[f"{m} {p}" for m, p, _ in ROUTES])
def test_every_route_needs_the_token(client, method, path, body):
    response = getattr(client, method)(path, **({"json": body} if body is not None else {}))
    assert response.status_code == 401
    wrong = {"Authorization": "Bearer nope"}
    response = getattr(client, method)(
        path, headers=wrong, **({"json": body} if body is not None else {})
    )
    assert response.status_code == 401


@pytest.mark.parametrize("method, path, body", ROUTES, ids=[f"{m} {p}" for m, p, _ in ROUTES])
def test_the_participant_screen_s_key_is_refused_by_every_other_route(client, method, path, body):
    """The participant's key can see the slave's camera, not command: 403, nothing done."""
    from haptwin.server.participant_camera import participant_key

    key = participant_key(TOKEN)
    json_body = {"json": body} if body is not None else {}
    for how in ({"headers": {"Authorization": f"Bearer {key}"}}, {"params": {"key": key}}):
        response = getattr(client, method)(path, **how, **json_body)
        assert response.status_code == 403, (how, response.text)
        assert "not command" in response.json()["detail"]
    if path == "/api/estop":
        assert not client.get("/api/health", headers=AUTH).json()["latched"]  # not pressed


def test_the_participant_screen_s_address_carries_its_key_and_admits_only_it(client):
    from haptwin.server.participant_camera import participant_key

    status = client.get("/api/participant", headers=AUTH).json()
    assert status["url"] == f"/participant?key={participant_key(TOKEN)}"
    assert status["watched"] is False and status["fps"] == 0.0  # nobody watches: no drawing
    assert client.get(status["url"]).status_code == 200
    assert client.get("/participant?key=not-the-key").status_code == 401
    assert client.get("/api/participant/frame.jpg?key=not-the-key").status_code == 401
    assert client.get("/api/participant/frame.jpg?after=-1", headers=AUTH).status_code == 422


def test_state_and_health(client):
    health = client.get("/api/health", headers=AUTH).json()
    assert health["ok"] is True and health["control"]["alive"] is True
    state = settle(client)
    assert state["condition"] in ("none", "position", "torque")
    assert len(state["master"]["q"]) == 7 and len(state["obstacles"]) == 3
    # the simulated pair aligned at start-up and is coupled, as a real pair reports it
    assert state["phase"] == {"master": "coupled", "slave": "coupled"}
    arms = client.get("/api/health", headers=AUTH).json()["control"]["arms"]
    assert {role: arm["phase"] for role, arm in arms.items()} == state["phase"]


def test_condition_weights_and_fixture_take_effect(client):
    assert (
        client.put("/api/condition", json={"condition": "position"}, headers=AUTH).status_code
        == 200
    )
    assert (
        client.put("/api/weights", json={"real": 0.5, "virtual": 0.0}, headers=AUTH).status_code
        == 200
    )
    assert (
        client.put("/api/fixture", json={"gain": 6.0, "distance": 0.1}, headers=AUTH).status_code
        == 200
    )
    state = settle(client, 0.8)
    assert state["condition"] == "position"
    assert state["weights"] == {"real": 0.5, "virtual": 0.0}
    assert state["fixture"] == {"gain": 6.0, "distance": 0.1}


@pytest.mark.parametrize(
    "path, body",
    [
        ("/api/condition", {"condition": "force"}),
        ("/api/weights", {"real": 7, "virtual": 1}),
        ("/api/weights", {"real": "NaN", "virtual": 1}),
        ("/api/fixture", {"gain": -1, "distance": 0.07}),
        ("/api/condition", {"condition": "none", "extra": 1}),
    ],
)
def test_bad_input_is_a_422_and_changes_nothing(client, path, body):
    client.put("/api/condition", json={"condition": "torque"}, headers=AUTH)
    client.put("/api/weights", json={"real": 1.0, "virtual": 1.0}, headers=AUTH)
    before = settle(client, 0.8)  # weights ramp at 2 /s
    response = client.put(path, json=body, headers=AUTH)
    assert response.status_code == 422
    assert response.json()["detail"]
    after = settle(client)
    assert after["condition"] == before["condition"] and after["weights"] == before["weights"]


def test_the_link_takes_effect_and_each_side_measures_it(client):
    response = client.put("/api/link", json={"delay_ms": 30, "passivity": "tdpa"}, headers=AUTH)
    assert response.status_code == 200, response.text
    try:
        link = {"delay_ms": 30.0, "jitter_ms": 0.0, "loss": 0.0, "passivity": "tdpa"}
        assert response.json()["data"]["link"] == link
        time.sleep(0.5)
        got = client.get("/api/link", headers=AUTH).json()
        assert got["settings"] == link
        assert got["measured"]["delay_ms"] == {"master": 30.0, "slave": 30.0}
        assert got["measured"]["loss"] == {"master": 0.0, "slave": 0.0}
        assert settle(client)["link"]["delay_ms"]["master"] == 30.0
        for body in (
            {"delay_ms": 5000},
            {"loss": 0.9},
            {"jitter_ms": "NaN"},
            {"passivity": "magic"},
            {"delay_ms": 10, "bandwidth": 3},
        ):
            refused = client.put("/api/link", json=body, headers=AUTH)
            assert refused.status_code == 422 and refused.json()["detail"], body
        assert client.get("/api/link", headers=AUTH).json()["settings"] == link
    finally:
        client.put("/api/link", json={}, headers=AUTH)
    deadline = time.monotonic() + 10
    while settle(client, 0.1)["phase"] != {"master": "coupled", "slave": "coupled"}:
        assert time.monotonic() < deadline, "the arms did not couple again on the new link"


def test_obstacles_add_move_refuse_and_delete(client):
    n = len(client.get("/api/obstacles", headers=AUTH).json())
    version = settle(client)["layout_version"]
    assert (
        client.post(
            "/api/obstacles", json={"name": "post_a", "x": 0.40, "y": 0.12}, headers=AUTH
        ).status_code
        == 201
    )
    assert (
        client.put("/api/obstacles/post_a", json={"x": 0.42, "y": 0.12}, headers=AUTH).json()["x"]
        == 0.42
    )
    refused = client.put("/api/obstacles/post_a", json={"x": 0.50, "y": 0.30}, headers=AUTH)
    assert refused.status_code == 422 and "overlaps the finish_hole" in refused.json()["detail"]
    nan = client.post(
        "/api/obstacles",
        content=b'{"name": "n", "x": NaN, "y": 0.1}',
        headers={**AUTH, "Content-Type": "application/json"},
    )
    assert nan.status_code == 422
    assert client.get("/api/obstacles", headers=AUTH).json()[-1]["x"] == 0.42  # unchanged
    assert client.delete("/api/obstacles/post_a", headers=AUTH).status_code == 200
    assert client.delete("/api/obstacles/post_a", headers=AUTH).status_code == 404
    assert len(client.get("/api/obstacles", headers=AUTH).json()) == n
    assert settle(client)["layout_version"] == version + 3


def test_trial_start_stop_and_list(client):
    r = client.post("/api/trials", json={"participant_seed": 2}, headers=AUTH)
    assert r.status_code == 201, r.text
    trial = r.json()
    state = settle(client, 3.0)
    assert state["trial_state"] in ("armed", "running"), (state["trial_state"], state["faults"])
    # The trial's clock comes with the state (a page opened mid-trial shows it at once).
    assert (state["trial_clock_s"] > 0.0) == (state["trial_state"] == "running"), state
    stopped = client.post("/api/trials/current/stop", headers=AUTH)
    assert stopped.status_code == 200, stopped.text
    assert client.get(f"/api/trials/{trial['id']}", headers=AUTH).json()["participant_seed"] == 2
    assert settle(client)["trial_state"] == "aborted"
    again = client.post("/api/trials/current/stop", headers=AUTH)
    assert again.status_code == 409 and "no trial" in again.json()["detail"]
    assert any(t["id"] == trial["id"] for t in client.get("/api/trials", headers=AUTH).json())
    assert client.get("/api/trials/999", headers=AUTH).status_code == 404
    client.post("/api/reset", headers=AUTH)


def test_estop_latches_until_reset(client):
    assert client.post("/api/estop", headers=AUTH).status_code == 200
    state = settle(client)
    assert "estop" in state["faults"]["master"] and "estop" in state["faults"]["slave"]
    client.post("/api/reset", headers=AUTH)
    state = settle(client)
    assert not state["faults"]["master"] and not state["faults"]["slave"]


def test_the_link_outage_drill_stops_both_arms_until_a_reset(client):
    for body in ({"seconds": 0}, {"seconds": 11}, {"seconds": "1"}, {}, {"seconds": 1, "x": 1}):
        refused = client.post("/api/link/outage", json=body, headers=AUTH)
        assert refused.status_code == 422 and refused.json()["detail"], body
    state = settle(client)
    assert not state["faults"]["master"] and not state["faults"]["slave"]  # nothing cut
    drill = client.post("/api/link/outage", json={"seconds": 0.5}, headers=AUTH)
    assert drill.status_code == 200, drill.text
    time.sleep(1.0)  # the link delivers again: the stop stays latched
    state = settle(client)
    assert "stale_packet" in state["faults"]["master"]
    assert "stale_packet" in state["faults"]["slave"]
    assert client.post("/api/reset", headers=AUTH).status_code == 200
    state = settle(client)
    assert not state["faults"]["master"] and not state["faults"]["slave"]


def test_a_latched_stop_refuses_what_could_move_an_arm_until_reset(client):
    client.put("/api/autopilot", json={"on": False}, headers=AUTH)
    assert client.post("/api/estop", headers=AUTH).status_code == 200
    trials = client.get("/api/trials", headers=AUTH).json()
    for method, path, body in (
        ("post", "/api/trials", {"participant_seed": 3, "autopilot": True}),
        ("put", "/api/autopilot", {"on": True}),
        ("put", "/api/hand", {"x": 0.5, "y": -0.3, "z": 0.2}),
    ):
        r = getattr(client, method)(path, json=body, headers=AUTH)
        assert r.status_code == 409, (path, r.text)
        assert r.json()["latched"] == ["estop"], r.json()
        assert r.json()["detail"].endswith("reset first")
    assert "estop" in client.get("/api/health", headers=AUTH).json()["latched"]
    state = settle(client)
    # Still stopped, the autopilot still off, no trial armed.
    assert "estop" in state["faults"]["master"] and "estop" in state["faults"]["slave"]
    assert state["autopilot"] is False and state["trial_state"] != "armed"
    assert client.get("/api/trials", headers=AUTH).json() == trials
    assert client.post("/api/reset", headers=AUTH).status_code == 200
    r = client.post("/api/trials", json={}, headers=AUTH)  # after the reset it starts
    assert r.status_code == 201, r.text
    client.post("/api/trials/current/stop", headers=AUTH)
    client.post("/api/reset", headers=AUTH)


def test_hand_target_moves_the_master_and_is_refused_under_autopilot(client):
    client.put("/api/autopilot", json={"on": False}, headers=AUTH)
    x0 = settle(client)["master"]["x"]
    target = {"x": x0[0], "y": x0[1], "z": x0[2] + 0.05}
    assert client.put("/api/hand", json=target, headers=AUTH).status_code == 200
    assert settle(client, 1.5)["master"]["x"][2] > x0[2] + 0.03
    far = client.put("/api/hand", json={"x": 2.0, "y": 0.0, "z": 0.0}, headers=AUTH)
    assert far.status_code == 422
    client.put("/api/autopilot", json={"on": True}, headers=AUTH)
    busy = client.put("/api/hand", json=target, headers=AUTH)
    assert busy.status_code == 409 and "autopilot" in busy.json()["detail"]
    client.put("/api/autopilot", json={"on": False}, headers=AUTH)
    client.post("/api/reset", headers=AUTH)


def test_the_stream_sends_telemetry_at_30hz(client):
    with client.websocket_connect(f"/api/stream?token={TOKEN}") as ws:
        start = time.monotonic()
        messages = [ws.receive_json() for _ in range(15)]
        elapsed = time.monotonic() - start
    assert all("t" in m and "torque_error_nm" in m for m in messages)
    assert messages[-1]["t"] > messages[0]["t"]
    assert elapsed < 15 / 30 * 3  # about 30 Hz, with room for a slow machine


def test_the_stream_refuses_without_token(client):
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect), client.websocket_connect("/api/stream") as ws:
        ws.receive_json()


def test_the_page_sets_a_cookie_and_drops_the_token_from_the_url(client):
    fresh = TestClient(client.app)
    assert fresh.get("/").status_code == 401
    response = fresh.get(f"/?token={TOKEN}", follow_redirects=False)
    assert response.status_code == 303 and response.headers["location"] == "/"
    assert "httponly" in response.headers["set-cookie"].lower()
    page = fresh.get("/")
    assert page.status_code == 200 and "haptwin" in page.text
    assert fresh.get("/api/state").status_code == 200  # the cookie authorises the API
    assert fresh.get("/?token=wrong").status_code == 401


def test_dragging_in_the_3d_view_moves_obstacles_or_says_why(client):
    from haptwin.server.app import create_app as make

    supervisor = client.app.state.console.supervisor
    app = make(supervisor, TOKEN, view=True)
    console = app.state.console
    try:
        with TestClient(app) as c:
            info = c.get("/api/view", headers=AUTH).json()
            assert info["port"] == console.view.port and info["key"] not in ("", TOKEN)
            # viser's page holds nothing of the run (its websocket needs the token or the
            # key), and only the console's own page may frame it.
            page = c.get("/view/")
            assert page.status_code == 200 and "<html" in page.text[:2000].lower()
            assert info["key"] not in page.text and TOKEN not in page.text
            assert page.headers["content-security-policy"] == "frame-ancestors 'self'"
            gizmos = console.view._gizmos
            assert set(gizmos) == set(console.obstacles)
            # What a drag ending on the start hole does: refused, with the reason.
            assert "overlaps the start_hole" in console.move_obstacle("obstacle_3", 0.50, -0.30)
            assert console.obstacles["obstacle_3"].x == 0.46
            # A drag to a free spot moves it, and the view follows.
            assert console.move_obstacle("obstacle_3", 0.45, -0.02) is None
            assert c.get("/api/obstacles", headers=AUTH).json()[2]["x"] == 0.45
            np.testing.assert_allclose(
                console.view._gizmos["obstacle_3"].position[:2], [0.45, -0.02]
            )
            # The hand gizmo: refused far away, accepted near the master's hand.
            assert "workspace" in console.hand_target(2.0, 0.0, 0.0)
            assert console.hand_target(0.5, -0.3, 0.0) is None
    finally:
        console.view.close()
        client.post("/api/reset", headers=AUTH)
        client.put("/api/obstacles/obstacle_3", json={"x": 0.46, "y": -0.06}, headers=AUTH)


def _until(predicate, timeout=3.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.05)
    return predicate()


def test_the_view_is_not_posed_while_every_page_is_hidden(client):
    from starlette.websockets import WebSocketDisconnect

    from haptwin.server.app import create_app as make

    supervisor = client.app.state.console.supervisor
    app = make(supervisor, TOKEN, view=True)
    console, view = app.state.console, app.state.console.view
    client.put("/api/autopilot", json={"on": False}, headers=AUTH)
    x0 = settle(client)["master"]["x"]
    up = {"x": x0[0], "y": x0[1], "z": x0[2] + 0.05}
    try:
        with TestClient(app) as c, c.websocket_connect(f"/api/stream?token={TOKEN}") as ws:
            ws.receive_json()
            assert _until(lambda: console.pages.counts() == {"pages": 1, "visible": 1})
            ws.send_json({"visible": False})  # the page's tab is hidden
            assert _until(lambda: not console.pages.someone_looks())
            posed, skipped = view.frames_posed, view.frames_unwatched
            assert c.put("/api/hand", json=up, headers=AUTH).status_code == 200
            time.sleep(1.0)  # the master moves 5 cm: nothing is posed
            assert view.frames_posed == posed and view.frames_unwatched > skipped
            info = c.get("/api/view", headers=AUTH).json()
            assert info["pages"] == {"pages": 1, "visible": 0}
            assert info["frames_posed"] == posed
            # A hidden page gets one message a second, not 30: once what was sent before
            # is read, simulated time steps about 1 s from one message to the next.
            start, times = time.monotonic(), []
            while time.monotonic() - start < 2.5:
                times.append(ws.receive_json()["t"])
            assert times[-1] - times[-2] > 0.5, times[-5:]
            ws.send_json({"visible": True})  # shown again: the view catches up
            assert _until(lambda: view.frames_posed > posed)
            # Anything else closes the stream and changes nothing.
            ws.send_text("hidden")
            with pytest.raises(WebSocketDisconnect) as closed:
                for _ in range(200):
                    ws.receive_json()
            assert closed.value.code == 1003
        assert _until(lambda: console.pages.counts()["pages"] == 0)
        assert console.pages.someone_looks()  # no page: a view on its own is posed
    finally:
        view.close()
        client.put("/api/hand", json={"x": x0[0], "y": x0[1], "z": x0[2]}, headers=AUTH)
        client.post("/api/reset", headers=AUTH)
