"""The console's door (issue 12, rules 3 and 4) against a real control process.

Rule 3: writes and websockets only from the console's own origin; cookie writes need
``X-Haptwin-Client: console``; bearer clients need no header. Rule 4: the token is checked
before a body is read; malformed tokens are a 401; bodies over 1 MiB are a 413.
"""

import asyncio
import time

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app
from haptwin.server.guard import MAX_BODY

TOKEN = "guard-token-456"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
PAGE = {"X-Haptwin-Client": "console"}
OWN = "http://testserver"  # TestClient's Host is "testserver"
OTHER = "http://testserver:9999"  # another port of the same host: same site, other origin


@pytest.fixture(scope="module")
def client():
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    supervisor.start()
    with TestClient(create_app(supervisor, TOKEN)) as c:
        yield c
    supervisor.stop()


@pytest.fixture
def browser(client):
    """A client holding the page's cookie, as a browser that opened the console has."""
    page = TestClient(client.app)
    assert page.get(f"/?token={TOKEN}", follow_redirects=False).status_code == 303
    return page


def faults(client) -> list[str]:
    time.sleep(0.15)
    state = client.get("/api/state", headers=AUTH).json()
    return state["faults"]["master"] + state["faults"]["slave"]


def obstacle(client, name="obstacle_1") -> dict:
    return next(o for o in client.get("/api/obstacles", headers=AUTH).json() if o["name"] == name)


# -- rule 3: origin and the page's header ------------------------------------------------


def test_cookie_writes_need_the_page_header_and_the_own_origin(client, browser):
    client.post("/api/reset", headers=AUTH)
    assert "estop" not in faults(client)
    # A cross-site form can carry the cookie but not the header: refused, nothing latched.
    assert browser.post("/api/estop").status_code == 403
    assert browser.post("/api/estop", headers={"Origin": OWN}).status_code == 403
    # A script on another port of the same host can add the header; its Origin gives it away.
    assert browser.post("/api/estop", headers={**PAGE, "Origin": OTHER}).status_code == 403
    assert browser.post("/api/estop", headers={**PAGE, "Origin": "null"}).status_code == 403
    assert "estop" not in faults(client)
    # The console page itself: the header, its own origin.
    assert browser.post("/api/estop", headers={**PAGE, "Origin": OWN}).status_code == 200
    assert "estop" in faults(client)
    assert browser.post("/api/reset", headers={**PAGE, "Origin": OTHER}).status_code == 403
    assert "estop" in faults(client)  # the foreign reset did not clear the latch
    assert browser.post("/api/reset", headers=PAGE).status_code == 200
    assert "estop" not in faults(client)
    # Reads with the cookie need no header.
    assert browser.get("/api/health").status_code == 200
    # No other origin may frame the page (and overlay its buttons).
    page = browser.get("/")
    assert page.status_code == 200
    assert page.headers["content-security-policy"] == "frame-ancestors 'self'"


def test_bearer_clients_need_no_header_but_a_foreign_origin_is_refused(client):
    before = obstacle(client)
    moved = {"x": before["x"] + 0.01, "y": before["y"]}
    assert (
        client.put("/api/obstacles/obstacle_1", json=moved, headers={**AUTH, "Origin": OTHER})
    ).status_code == 403
    assert obstacle(client) == before
    response = client.put("/api/obstacles/obstacle_1", json=moved, headers=AUTH)
    assert response.status_code == 200 and obstacle(client)["x"] == pytest.approx(moved["x"])
    back = {"x": before["x"], "y": before["y"]}
    assert client.put("/api/obstacles/obstacle_1", json=back, headers=AUTH).status_code == 200


def test_the_stream_only_from_the_own_origin(client, browser):
    with browser.websocket_connect("/api/stream", headers={"Origin": OWN}) as ws:
        assert "t" in ws.receive_json()
    for headers in ({"Origin": OTHER}, {}):  # another origin; a cookie without any Origin
        with (
            pytest.raises(WebSocketDisconnect),
            browser.websocket_connect("/api/stream", headers=headers) as ws,
        ):
            ws.receive_json()
    # A program with the token (no cookie, no Origin) still reads it.
    with client.websocket_connect("/api/stream", headers=AUTH) as ws:
        assert "t" in ws.receive_json()


# -- rule 4: the token before the body, malformed tokens, body size ----------------------


def _call(app, method: str, path: str, headers: dict[str, bytes], chunk: bytes, chunks: int):
    """Send a request straight to the ASGI app; the status, and how many times the body
    was read (``receive``)."""
    reads = 0
    sent: list[dict] = []

    async def receive() -> dict:
        nonlocal reads
        reads += 1
        if reads > chunks:
            return {"type": "http.disconnect"}
        return {"type": "http.request", "body": chunk, "more_body": reads < chunks}

    async def send(message: dict) -> None:
        sent.append(message)

    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": method,
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "root_path": "",
        "query_string": b"",
        "headers": [(b"host", b"testserver")]
        + [(k.lower().encode(), v) for k, v in headers.items()],
        "client": ("127.0.0.1", 50000),
        "server": ("testserver", 80),
    }
    asyncio.run(app(scope, receive, send))
    start = next(m for m in sent if m["type"] == "http.response.start")
    return start["status"], reads


MIB = 1 << 20


def test_without_the_token_a_large_body_is_refused_unread(client):
    before = obstacle(client)
    for auth in ({}, {"authorization": b"Bearer nope"}, {"authorization": "Bearer tök".encode()}):
        # 100 MB announced: the 401 comes before a byte of it is read.
        headers = {"content-type": b"application/json", "content-length": b"104857600", **auth}
        status, reads = _call(
            client.app, "PUT", "/api/obstacles/obstacle_1", headers, b"x" * MIB, 100
        )
        assert (status, reads) == (401, 0)
        # Chunked, no length: the same.
        headers = {"content-type": b"application/json", "transfer-encoding": b"chunked", **auth}
        status, reads = _call(client.app, "POST", "/api/studies", headers, b"x" * MIB, 100)
        assert (status, reads) == (401, 0)
    assert obstacle(client) == before


def test_bodies_over_one_mib_are_a_413(client):
    before = obstacle(client)
    token = {"authorization": f"Bearer {TOKEN}".encode(), "content-type": b"application/json"}
    status, reads = _call(
        client.app,
        "PUT",
        "/api/obstacles/obstacle_1",
        {**token, "content-length": str(MAX_BODY + 1).encode()},
        b" " * (MAX_BODY + 1),
        1,
    )
    assert (status, reads) == (413, 0)
    # Chunked without a length: refused once what was read passes 1 MiB (17 chunks of 64 KiB).
    status, reads = _call(
        client.app, "PUT", "/api/obstacles/obstacle_1", token, b" " * (64 * 1024), 1000
    )
    assert (status, reads) == (413, 17)

    # The same through HTTP, a chunked body of 2 MiB of JSON whitespace and a valid move.
    def body():
        yield b'{"x": 0.6, "y": 0.0}'
        for _ in range(32):
            yield b" " * (64 * 1024)

    assert client.put("/api/obstacles/obstacle_1", content=body(), headers=AUTH).status_code == 413
    assert obstacle(client) == before
    # A body under the limit, chunked, still gets through.
    small = {"x": before["x"], "y": before["y"]}
    assert client.put("/api/obstacles/obstacle_1", json=small, headers=AUTH).status_code == 200


@pytest.mark.parametrize(
    "method, path",
    [("get", "/api/health"), ("post", "/api/estop"), ("put", "/api/hand"), ("get", "/api/studies")],
)
def test_a_malformed_token_is_a_401(client, method, path):
    for value in ("Bearer t\u00f6ken".encode(), b"Bearer \xff\xfe", b"Bearer ", b"Bearer"):
        response = getattr(client, method)(path, headers={"Authorization": value})
        assert response.status_code == 401, value
    cookie = {"Cookie": "haptwin_token=t\u00f6ken".encode(), **PAGE}
    assert getattr(client, method)(path, headers=cookie).status_code == 401
