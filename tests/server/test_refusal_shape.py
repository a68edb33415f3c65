"""Refusals without a control process: a stopped one's telemetry is a 503, not a 500."""

from unittest import mock

from fastapi.testclient import TestClient

from haptwin.control.ipc.ring import RingClosed
from haptwin.server.app import create_app

AUTH = {"Authorization": "Bearer t"}


def test_strict_inputs_a_stopped_control_processs_telemetry_is_a_503():
    supervisor = mock.MagicMock()
    supervisor.config.sim.scene.layout.obstacles = ()
    supervisor.config.coupling.fixture.distance = 0.07
    supervisor.reader.return_value.latest.side_effect = RingClosed("the ring x was closed")
    client = TestClient(create_app(supervisor, "t"))
    for method, path, body in (
        ("get", "/api/state", None),
        ("get", "/api/link", None),
    ):
        r = client.request(method.upper(), path, headers=AUTH, json=body)
        assert r.status_code == 503, r.text
        assert r.json() == {"detail": "the ring x was closed; restart it"}
