"""One bound, two doors: the console's API and the config file refuse the same value,
both from the ``Range`` the configuration type states (``ranges``)."""

import time

import pytest
from fastapi.testclient import TestClient

from haptwin.control.config import FIXTURE_DISTANCE_M, FIXTURE_GAIN_N, WEIGHT
from haptwin.errors import ConfigError
from haptwin.runtime.config_file import load_settings
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server import schemas as s
from haptwin.server.app import create_app
from haptwin.task.layout import OBSTACLE_COORDINATE_M, OBSTACLE_HEIGHT_M, OBSTACLE_RADIUS_M

TOKEN = "bounds-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def client():
    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.start()
    with TestClient(create_app(supervisor, TOKEN)) as c:
        deadline = time.monotonic() + 60  # a loaded machine: the first row may take a while
        while c.get("/api/state", headers=AUTH).status_code == 503:
            assert time.monotonic() < deadline, "no telemetry from the control process"
            time.sleep(0.05)
        yield c
    supervisor.stop()


# (the bound, the config key it guards, a file with {v} in that key, the API request
# with {v} in the same setting, the schema and its field)
CASES = [
    (
        WEIGHT,
        "coupling.weights.real",
        "[coupling]\nweights = {{ real = {v} }}\n",
        ("put", "/api/weights", lambda v: {"real": v, "virtual": 1.0}),
        (s.WeightsIn, {"virtual": 1.0}, "real"),
    ),
    (
        FIXTURE_GAIN_N,
        "coupling.fixture.gain",
        "[coupling]\nfixture = {{ gain = {v} }}\n",
        ("put", "/api/fixture", lambda v: {"gain": v, "distance": 0.07}),
        (s.FixtureIn, {"distance": 0.07}, "gain"),
    ),
    (
        FIXTURE_DISTANCE_M,
        "coupling.fixture.distance",
        "[coupling]\nfixture = {{ distance = {v} }}\n",
        ("put", "/api/fixture", lambda v: {"gain": 4.0, "distance": v}),
        (s.FixtureIn, {"gain": 4.0}, "distance"),
    ),
    (
        OBSTACLE_RADIUS_M,
        "obstacles[0].radius",
        '[[obstacles]]\nname = "post"\nx = 0.45\ny = 0.0\nradius = {v}\n',
        ("post", "/api/obstacles", lambda v: {"name": "post", "x": 0.62, "y": -0.02, "radius": v}),
        (s.ObstacleIn, {"name": "post", "x": 0.62, "y": -0.02}, "radius"),
    ),
    (
        OBSTACLE_HEIGHT_M,
        "obstacles[0].height",
        '[[obstacles]]\nname = "post"\nx = 0.45\ny = 0.0\nheight = {v}\n',
        ("put", "/api/obstacles/obstacle_1", lambda v: {"x": 0.62, "y": -0.02, "height": v}),
        (s.ObstacleMove, {"x": 0.62, "y": -0.02}, "height"),
    ),
    (
        OBSTACLE_COORDINATE_M,
        "obstacles[0].x",
        '[[obstacles]]\nname = "post"\nx = {v}\ny = 0.0\n',
        ("put", "/api/obstacles/obstacle_1", lambda v: {"x": v, "y": 0.0}),
        (s.ObstacleMove, {"y": 0.0}, "x"),
    ),
]
IDS = ["weight", "fixture-gain", "fixture-distance", "obstacle-radius", "obstacle-height", "x"]


def outside(bound) -> list[float]:
    """Values just beyond ``bound``: above its top, and at or below its bottom."""
    below = bound.low if bound.low_open else bound.low - 0.01
    return [bound.high + 0.01, below]


def refused_by_the_file(tmp_path, text: str) -> str:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_settings(path)
    return str(exc.value)


@pytest.mark.parametrize("bound, key, text, request_, schema", CASES, ids=IDS)
def test_the_api_and_the_file_refuse_the_same_values(
    client, tmp_path, bound, key, text, request_, schema
):
    method, path, body = request_
    before = client.get("/api/state", headers=AUTH).json()
    for value in outside(bound):
        message = refused_by_the_file(tmp_path, text.format(v=value))
        assert key in message and str(bound) in message
        r = getattr(client, method)(path, headers=AUTH, json=body(value))
        assert r.status_code == 422, (value, r.text)
        assert r.json()["errors"][0]["loc"][-1] == key.rsplit(".", 1)[-1]
    after = client.get("/api/state", headers=AUTH).json()
    assert (after["weights"], after["fixture"]) == (before["weights"], before["fixture"])
    names = [o["name"] for o in client.get("/api/obstacles", headers=AUTH).json()]
    assert "post" not in names and "obstacle_1" in names


@pytest.mark.parametrize("bound, key, text, request_, schema", CASES, ids=IDS)
def test_the_api_and_the_file_accept_the_bound_itself(tmp_path, bound, key, text, request_, schema):
    model, rest, field = schema
    path = tmp_path / "c.toml"
    path.write_text(text.format(v=bound.high))
    load_settings(path)  # no error
    assert getattr(model(**rest, **{field: bound.high}), field) == bound.high


def test_the_bounds_are_the_configuration_types_own():
    # The type that holds a setting refuses what both doors refuse (third check, same bound).
    from haptwin.control.config import ChannelWeights, FixtureConfig
    from haptwin.task.layout import ObstacleConfig

    with pytest.raises(ConfigError, match=r"weights.real"):
        ChannelWeights(real=WEIGHT.high + 0.01)
    with pytest.raises(ConfigError, match=r"fixture.distance"):
        FixtureConfig(distance=FIXTURE_DISTANCE_M.low)
    with pytest.raises(ConfigError, match=r"radius"):
        ObstacleConfig("post", (0.62, -0.02), radius=OBSTACLE_RADIUS_M.high + 0.01)
    assert ObstacleConfig("post", (0.62, -0.02), radius=OBSTACLE_RADIUS_M.high).radius == 0.1
