"""Obstacles moved, added or removed in the console are there again after a restart
with the same data folder, in the console's list and in a new control process."""

from fastapi.testclient import TestClient

from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server import obstacle_store
from haptwin.server.app import create_app

TOKEN = "obstacle-store-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def _console(data_dir):
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    supervisor.start()
    return supervisor, TestClient(create_app(supervisor, TOKEN, data_dir=data_dir))


def test_obstacles_survive_a_restart_of_the_console(tmp_path):
    supervisor, client = _console(tmp_path)
    with client:
        names = [o["name"] for o in client.get("/api/obstacles", headers=AUTH).json()]
        assert "obstacle_1" in names and "obstacle_3" in names
        body = {"x": 0.45, "y": 0.10, "radius": 0.03}
        assert client.put("/api/obstacles/obstacle_1", json=body, headers=AUTH).status_code == 200
        assert client.delete("/api/obstacles/obstacle_3", headers=AUTH).status_code == 200
        added = {"name": "kept", "x": 0.40, "y": -0.15}
        assert client.post("/api/obstacles", json=added, headers=AUTH).status_code == 201
    client.app.state.console.close()
    supervisor.stop()
    saved = {o.name: o for o in obstacle_store.load(tmp_path / obstacle_store.FILE_NAME)}
    assert set(saved) == {*names} - {"obstacle_3"} | {"kept"}

    supervisor, client = _console(tmp_path)
    with client:
        after = {o["name"]: o for o in client.get("/api/obstacles", headers=AUTH).json()}
        assert set(after) == set(saved)
        assert (after["obstacle_1"]["x"], after["obstacle_1"]["radius"]) == (0.45, 0.03)
        # The new control process has them too: it refuses to add one that exists, and
        # accepts obstacle_3's name again since it was removed there as well.
        again = client.post("/api/obstacles", json=added, headers=AUTH)
        assert again.status_code == 409 and "kept" in again.text
        back = {"name": "obstacle_3", "x": 0.40, "y": 0.20}
        assert client.post("/api/obstacles", json=back, headers=AUTH).status_code == 201
    client.app.state.console.close()
    supervisor.stop()


def test_an_unreadable_file_leaves_the_configured_obstacles(tmp_path):
    (tmp_path / obstacle_store.FILE_NAME).write_text("{not json")
    assert obstacle_store.load(tmp_path / obstacle_store.FILE_NAME) is None
