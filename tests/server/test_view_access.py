"""The 3D view's port gives no control without the token (issue 12, rule 2).

Against a real ``haptwin up`` (control process + viser): a bare websocket client on the
view port, speaking viser's protocol, drags an obstacle's gizmo and the hand gizmo; the
world does not change and the connection is closed. The same drags through the
console's relay at ``/view`` (cookie + own Origin) do move them, which shows the drag
messages themselves are right. The relay refuses a foreign Origin and a missing token.
"""

import asyncio
import json
import os
import subprocess
import sys
import time
import urllib.error
import urllib.request

import msgspec
import numpy as np
import pytest
import viser
import websockets
from viser import _messages as vm

from haptwin.sim.scene import SceneConfig
from tests.ports import free_port

TOKEN = "view-access-token"
PROTOCOL = f"viser-v{viser.__version__}"
MASTER_BASE = np.array(SceneConfig().master_base)


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view-access")
    token_file = folder / "token"
    token_file.write_text(TOKEN + "\n")
    token_file.chmod(0o600)
    port, view_port = free_port(), free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "haptwin.cli.main", "up", "--port", str(port)]
        + ["--view-port", str(view_port), "--token-file", str(token_file)]
        + ["--data", str(folder / "data"), "--overrun", "report"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "HAPTWIN_TOKEN": ""},
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        try:
            urllib.request.urlopen(f"{url}/api/health", timeout=1)
        except urllib.error.HTTPError:
            break  # 401 without the token: the server is up
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"haptwin up did not start: {proc.stdout.read()}") from None
            time.sleep(0.3)
    yield {"url": url, "port": port, "view_port": view_port}
    proc.terminate()
    proc.wait(20)


def get(console, path: str) -> dict | list:
    request = urllib.request.Request(
        console["url"] + "/api" + path, headers={"Authorization": f"Bearer {TOKEN}"}
    )
    with urllib.request.urlopen(request, timeout=10) as response:
        return json.loads(response.read())


def obstacles(console) -> dict[str, tuple[float, float]]:
    return {o["name"]: (o["x"], o["y"]) for o in get(console, "/obstacles")}


def wire(message: vm.Message) -> bytes:
    """A client-to-server viser message as the browser sends it (msgpack)."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


def drags(name: str, position: tuple[float, float, float]) -> list[bytes]:
    """What viser's client sends for one drag of gizmo ``name`` to ``position``."""
    camera = vm.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(1.9, -0.4, 1.1),
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=600,
        image_width=800,
        look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0),
    )
    return [
        wire(camera),
        wire(vm.TransformControlsDragStartMessage(name=name)),
        wire(
            vm.TransformControlsUpdateMessage(
                name=name, wxyz=(1.0, 0.0, 0.0, 0.0), position=tuple(map(float, position))
            )
        ),
        wire(vm.TransformControlsDragEndMessage(name=name)),
    ]


async def _session(url: str, messages: list[bytes], headers: dict[str, str]) -> int | None:
    """Connect, send ``messages``, read for a while; the close code if the server closed."""
    async with websockets.connect(
        url, subprotocols=[PROTOCOL], additional_headers=headers, max_size=None
    ) as ws:
        try:
            await asyncio.wait_for(ws.recv(), 10)  # the scene arrives
            for message in messages:
                await ws.send(message)
                await asyncio.sleep(0.05)
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                await asyncio.wait_for(ws.recv(), end - time.monotonic())
        except TimeoutError:
            return None
        except websockets.ConnectionClosed as closed:
            return closed.rcvd.code if closed.rcvd else -1
    return None


def session(url: str, messages: list[bytes], headers: dict[str, str] | None = None):
    return asyncio.run(_session(url, messages, headers or {}))


def wait_for(predicate, seconds: float = 20.0) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.2)
    return predicate()


def test_a_direct_viser_client_moves_nothing_and_the_relay_does(console):
    before = obstacles(console)
    hand = np.array(get(console, "/state")["hand_reference"])
    x1, y1 = before["obstacle_1"]
    x2, y2 = before["obstacle_2"]
    direct = f"ws://127.0.0.1:{console['view_port']}"
    # Straight to viser's port, as any local program or a web page could: dragged
    # obstacle_1 and the hand, and the connection is closed.
    code = session(
        direct,
        drags("/gizmos/obstacle_1", (x1, y1 + 0.03, 0.0))
        + drags("/gizmos/hand", tuple(MASTER_BASE + hand + [0.0, 0.04, 0.0])),
        {"Origin": "http://evil.example"},
    )
    assert code == 4403
    # Through the console's relay, as the page does: the same kind of drag moves obstacle_2
    # and the hand (so the messages above were well-formed).
    relay = f"ws://127.0.0.1:{console['port']}/view/"
    page = {"Cookie": f"haptwin_token={TOKEN}", "Origin": console["url"]}
    code = session(
        relay,
        drags("/gizmos/obstacle_2", (x2, y2 + 0.02, 0.0))
        + drags("/gizmos/hand", tuple(MASTER_BASE + hand + [0.03, 0.0, 0.0])),
        page,
    )
    assert code is None
    assert wait_for(lambda: obstacles(console)["obstacle_2"][1] == pytest.approx(y2 + 0.02))
    assert wait_for(
        lambda: np.allclose(
            get(console, "/state")["hand_reference"], hand + [0.03, 0, 0], atol=5e-3
        )
    )
    # The direct drags, sent earlier, changed nothing.
    assert obstacles(console)["obstacle_1"] == before["obstacle_1"]
    assert get(console, "/state")["hand_reference"][1] == pytest.approx(hand[1], abs=5e-3)


@pytest.mark.parametrize(
    "headers",
    [
        {"Cookie": f"haptwin_token={TOKEN}", "Origin": "http://127.0.0.1:1"},  # other origin
        {"Cookie": f"haptwin_token={TOKEN}"},  # the cookie without any Origin
        {"Cookie": "haptwin_token=wrong"},
        {},
    ],
    ids=["foreign-origin", "no-origin", "wrong-token", "no-token"],
)
def test_the_relay_checks_token_and_origin(console, headers):
    relay = f"ws://127.0.0.1:{console['port']}/view/"
    with pytest.raises(websockets.InvalidStatus) as refused:
        session(relay, [], headers)
    assert refused.value.response.status_code == 403


def test_the_view_key_opens_the_relay_from_the_partner_name_and_nothing_else(console):
    """The page frames the view from ``localhost`` (another site than ``127.0.0.1``),
    where the cookie does not go: its websocket presents the view key instead."""
    from haptwin.server.scene_view import view_key

    key = get(console, "/view")["key"]
    assert key == view_key(TOKEN) and TOKEN not in key
    before = obstacles(console)
    x2, y2 = before["obstacle_2"]
    partner = f"http://localhost:{console['port']}"
    relay = f"ws://localhost:{console['port']}/view?key={key}"
    code = session(relay, drags("/gizmos/obstacle_2", (x2, y2 - 0.02, 0.0)), {"Origin": partner})
    assert code is None
    assert wait_for(lambda: obstacles(console)["obstacle_2"][1] == pytest.approx(y2 - 0.02))
    # A wrong key, or the right one from a foreign page, is refused before viser sees it.
    wrong = key[:-1] + ("1" if key[-1] != "1" else "2")
    for url, origin in [
        (f"ws://localhost:{console['port']}/view?key={wrong}", partner),
        (relay, "http://evil.example"),
    ]:
        with pytest.raises(websockets.InvalidStatus) as refused:
            session(url, [], {"Origin": origin})
        assert refused.value.response.status_code == 403
    # The key is not the token: the API refuses it.
    request = urllib.request.Request(
        console["url"] + "/api/state", headers={"Authorization": f"Bearer {key}"}
    )
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(request, timeout=10)
    assert refused.value.code == 401
    # viser's page itself holds nothing and may be framed only by the console's page.
    with urllib.request.urlopen(f"{partner}/view/", timeout=30) as response:
        policy = response.headers["content-security-policy"]
        assert response.headers.get("x-frame-options") is None
        assert key not in response.read().decode()
    assert policy == f"frame-ancestors 'self' http://127.0.0.1:{console['port']}"


def _put(console, path: str, body: object, token: str | None = TOKEN) -> int:
    request = urllib.request.Request(
        console["url"] + "/api" + path,
        method="PUT",
        data=json.dumps(body).encode(),
        headers={"Content-Type": "application/json"}
        | ({"Authorization": f"Bearer {token}"} if token else {}),
    )
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_viser_panel_is_shown_only_with_the_token_and_a_valid_body(console):
    assert get(console, "/view")["panel"] is False  # a minimised bar until asked for
    assert _put(console, "/view/panel", {"show": True}, token=None) == 401
    assert _put(console, "/view/panel", {"show": "maybe"}) == 422
    assert _put(console, "/view/panel", {"show": True, "x": 1}) == 422
    assert get(console, "/view")["panel"] is False  # the refusals changed nothing
    assert _put(console, "/view/panel", {"show": True}) == 200
    assert get(console, "/view")["panel"] is True
    assert _put(console, "/view/panel", {"show": False}) == 200
    assert get(console, "/view")["panel"] is False
