"""Replays in the page: the routes that open a trial's ``.rrd`` in Rerun's web viewer,
served from the installed rerun-sdk behind the console's token."""

from urllib.parse import parse_qs, urlsplit

import pytest
from fastapi.testclient import TestClient

from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app
from haptwin.server.replay_viewer import VIEWER, offline_page

TOKEN = "replay-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.start()
    app = create_app(supervisor, TOKEN, data_dir=data)
    with TestClient(app) as c:
        c.service = app.state.console.study.service
        c.data_dir = data
        yield c
    app.state.console.close()
    supervisor.stop()


@pytest.fixture(scope="module")
def trials(client):
    """A study with one finished trial that has a recording, and one still pending."""
    service = client.service
    study = service.create_study("replay", trials_per_condition=1)
    person = service.add_participant(study["id"], "R01")
    done = service.next_trial(person["id"])
    rrd = client.data_dir / "trials" / "t" / "replay.rrd"
    rrd.parent.mkdir(parents=True)
    rrd.write_bytes(b"RRF2 a recording")
    service.transition(done["id"], "armed")
    service.finish(done["id"], "completed", "completed", ran=True, files={"rrd": str(rrd)})
    pending = [t for t in service.trials(study["id"]) if t["status"] == "pending"][0]
    return {"done": done["id"], "pending": pending["id"], "rrd": rrd}


@pytest.mark.parametrize(
    "path",
    [
        "/replay/study-trials/{done}",
        "/replay/study-trials/{done}/replay.rrd",
        "/replay/trials/{done}",
        "/replay/trials/{done}/replay.rrd",
        "/replay/viewer/",
        "/replay/viewer/re_viewer_bg.wasm",
    ],
)
def test_replay_needs_the_token(client, trials, path):
    url = path.format(**trials)
    assert client.get(url).status_code == 401
    wrong = client.get(url, headers={"Authorization": "Bearer wrong"})
    assert wrong.status_code == 401
    client.cookies.set("haptwin_token", "wrong")
    try:
        assert client.get(url).status_code == 401
    finally:
        client.cookies.clear()


def test_a_finished_study_trial_opens_its_recording_in_the_viewer(client, trials):
    r = client.get(f"/replay/study-trials/{trials['done']}", headers=AUTH, follow_redirects=False)
    assert r.status_code == 303
    target = urlsplit(r.headers["location"])
    assert target.path == "/replay/viewer/"
    (url,) = parse_qs(target.query)["url"]
    assert urlsplit(url).path == f"/replay/study-trials/{trials['done']}/replay.rrd"
    recording = client.get(urlsplit(url).path, headers=AUTH)
    assert recording.status_code == 200
    assert recording.content == trials["rrd"].read_bytes()


def test_the_console_route_finds_a_study_trial_by_its_number(client, trials):
    # One number for the database, the recording and the telemetry: the console page's
    # route reaches a study trial's recording by it.
    r = client.get(f"/replay/trials/{trials['done']}", headers=AUTH, follow_redirects=False)
    assert r.status_code == 303
    (url,) = parse_qs(urlsplit(r.headers["location"]).query)["url"]
    assert urlsplit(url).path == f"/replay/trials/{trials['done']}/replay.rrd"
    got = client.get(urlsplit(url).path, headers=AUTH)
    assert got.content == trials["rrd"].read_bytes()


@pytest.mark.parametrize("route", ["/replay/study-trials/{}", "/replay/trials/{}"])
def test_a_trial_without_a_recording_is_404_and_says_so(client, trials, route):
    for trial_id in (trials["pending"], 987654):
        r = client.get(route.format(trial_id), headers=AUTH, follow_redirects=False)
        assert r.status_code == 404
        assert str(trial_id) in r.json()["detail"]


def test_the_viewer_page_comes_from_the_package_with_nothing_from_the_internet(client):
    r = client.get("/replay/viewer/", headers=AUTH)
    assert r.status_code == 200
    page = r.text
    assert "re_viewer.js" in page and "re_viewer_bg.wasm" in page
    assert "fonts.googleapis.com" not in page and "fonts.gstatic.com" not in page
    assert '<meta name="rerun-analytics" content="off" />' in page
    csp = r.headers["content-security-policy"]
    assert "default-src 'self'" in csp and "connect-src 'self'" in csp
    assert VIEWER.host == "127.0.0.1"  # its own port is on loopback only
    script = client.get("/replay/viewer/re_viewer.js", headers=AUTH)
    assert script.status_code == 200 and "wasm_bindgen" in script.text
    assert client.get("/replay/viewer/signed-in", headers=AUTH).status_code == 404
    assert client.get("/replay/viewer/../../etc/passwd", headers=AUTH).status_code == 404


def test_offline_page_drops_external_links_and_turns_analytics_off():
    html = (
        "<html><head>\n"
        '<link rel="preconnect" href="https://fonts.googleapis.com" />\n'
        '<link\n  href="https://fonts.googleapis.com/css2?family=Inter" rel="stylesheet" />\n'
        '<link rel="icon" href="favicon.ico" />\n'
        '<meta name="rerun-analytics" content="on" />\n</head></html>'
    )
    page = offline_page(html)
    assert "https://" not in page
    assert '<link rel="icon" href="favicon.ico" />' in page
    assert '<meta name="rerun-analytics" content="off" />' in page
    bare = offline_page("<html><head></head></html>")
    assert '<meta name="rerun-analytics" content="off" />' in bare
