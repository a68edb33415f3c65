"""Registering the task's layout through the console, against a real control process
(batch pacing): the slave's measured peg tip, a refused request, the next start."""

import json
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from haptwin.control.ipc.layout import field
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server import layout_store
from haptwin.server.app import create_app
from haptwin.task.layout import TaskLayout

TOKEN = "layout-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.start()
    app = create_app(supervisor, TOKEN, data_dir=data)
    with TestClient(app) as c:
        c.data_dir = data
        c.supervisor = supervisor
        time.sleep(1.0)  # the peg settles in the start hole
        yield c
    app.state.console.close()
    supervisor.stop()


def test_registration_needs_the_token_and_refuses_bad_points(client):
    assert client.post("/api/layout/register", json={"point": "table"}).status_code == 401
    for body in ({"point": "shelf"}, {}, {"point": "table", "x": 1}):
        assert client.post("/api/layout/register", json=body, headers=AUTH).status_code == 422
    assert client.get("/api/layout", headers=AUTH).json()["registered"] is None
    assert not (client.data_dir / layout_store.FILE_NAME).exists()


def test_the_start_hole_registered_where_the_peg_stands_in_it(client):
    r = client.post("/api/layout/register", json={"point": "start_hole"}, headers=AUTH)
    assert r.status_code == 200, r.text
    body = r.json()
    tip = np.array(body["tip"])
    configured = TaskLayout().start_hole
    got = body["registered"]["start_hole"]
    # The simulated peg stands in the configured hole: its tip within the hole's play of
    # the centre and not below the bottom (it cannot pass through it), a few mm above
    # it as the neutral pose holds it; the block is placed to put its bottom there.
    assert np.hypot(*(np.array(got["xy"]) - configured.xy)) < 0.003, (got, tip)
    assert got["xy"] == pytest.approx(list(tip[:2]))
    assert got["height"] == pytest.approx(tip[2] - (-0.10) + configured.depth)
    assert configured.height - 0.001 <= got["height"] <= configured.height + 0.01, (got, tip)
    row = client.supervisor.reader().latest()
    assert np.allclose(field(row, "x_s"), tip, atol=0.002)  # the slave's measured tip
    saved = json.loads((client.data_dir / layout_store.FILE_NAME).read_text())
    assert saved.pop(layout_store.REGISTERED_KEY) == ["start_hole"]
    assert saved == body["registered"]
    assert layout_store.registered_points(client.data_dir) == ("start_hole",)
    # The running layout is unchanged until the next start; that start loads it.
    assert client.get("/api/layout", headers=AUTH).json()["points"]["start_hole"]["xy"] == [
        0.5,
        -0.3,
    ]
    assert layout_store.load(client.data_dir, TaskLayout()).start_hole.xy == tuple(got["xy"])


def test_no_registration_during_a_trial(client):
    before = (client.data_dir / layout_store.FILE_NAME).read_text()
    r = client.post("/api/trials", json={}, headers=AUTH)
    assert r.status_code == 201, r.text
    try:
        r = client.post("/api/layout/register", json={"point": "finish_hole"}, headers=AUTH)
        assert r.status_code == 409 and "trial" in r.json()["detail"]
        assert (client.data_dir / layout_store.FILE_NAME).read_text() == before
    finally:
        client.post("/api/trials/current/stop", headers=AUTH)


def test_haptwin_up_starts_on_the_layout_registered_in_its_data_folder(tmp_path):
    from haptwin.task.registration import registered
    from tests.server.console_proc import UpProcess

    moved = None
    registered_layout = registered(TaskLayout(), "finish_hole", np.array([0.52, 0.27, -0.07]))
    layout_store.save(tmp_path, registered_layout)
    up = UpProcess(tmp_path)
    try:
        moved = up.ok("GET", "/api/layout")["points"]["finish_hole"]
        assert "registered in" in up.output()  # it says so at start
    finally:
        up.close()
    assert moved == {"xy": [0.52, 0.27], "height": pytest.approx(0.08)}
