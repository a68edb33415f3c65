"""The participant screen's source: a rendered camera for a simulated slave, the lab's
own camera (``[camera] url``) for a real one, and a clear word when there is none."""

from __future__ import annotations

from unittest import mock

import pytest
from fastapi.testclient import TestClient

from haptwin.control.lab_config import ArmSpec, LabConfig
from haptwin.errors import ConfigError
from haptwin.runtime.config_file import load_config
from haptwin.server.app import create_app
from haptwin.server.participant_camera import participant_key

AUTH = {"Authorization": "Bearer t"}
LAB = """
[master]
robot = "fr3"
address = "172.16.0.2"
[slave]
robot = "fr3"
address = "172.16.0.3"
"""


def _client(lab: LabConfig) -> TestClient:
    supervisor = mock.MagicMock()
    supervisor.config.sim.scene.layout.obstacles = ()
    supervisor.config.coupling.fixture.distance = 0.07
    supervisor.lab = lab
    return TestClient(create_app(supervisor, "t"))


def test_a_lab_file_names_the_slave_s_camera_by_its_mjpeg_address(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(LAB + '[camera]\nurl = "http://10.0.0.5:8080/stream.mjpg"\n')
    assert load_config(path)[1].camera_url == "http://10.0.0.5:8080/stream.mjpg"
    for bad in ('url = "file:///etc/passwd"', 'url = "http://"', "url = 3", 'address = "x"', ""):
        path.write_text(LAB + f"[camera]\n{bad}\n")
        with pytest.raises(ConfigError, match="camera"):
            load_config(path)


def test_a_real_slave_s_screen_shows_the_lab_s_camera():
    url = "http://10.0.0.5:8080/stream.mjpg?a=1&b=2"
    lab = LabConfig(ArmSpec("fr3", "172.16.0.2"), ArmSpec("fr3", "172.16.0.3"), camera_url=url)
    client = _client(lab)
    status = client.get("/api/participant", headers=AUTH).json()
    assert status["source"] == "lab camera" and status["camera_url"] == url
    assert status["error"] == ""
    page = client.get(status["url"])
    assert page.status_code == 200
    assert 'src="http://10.0.0.5:8080/stream.mjpg?a=1&amp;b=2"' in page.text  # escaped


def test_a_real_slave_without_a_camera_says_what_to_name():
    lab = LabConfig(ArmSpec("fr3", "172.16.0.2"), ArmSpec("fr3", "172.16.0.3"))
    client = _client(lab)
    status = client.get("/api/participant", headers=AUTH).json()
    assert "[camera] url" in status["error"]
    frame = client.get(f"/api/participant/frame.jpg?key={participant_key('t')}")
    assert frame.status_code == 503 and "[camera] url" in frame.json()["detail"]
