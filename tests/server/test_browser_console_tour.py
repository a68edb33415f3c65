"""The console page as a lab's day needs it, in headless Chromium (issue 32): a trial's
result with the paper's measures and its files, a 3D view whose table no overlay
covers, refusals in view, the trial controls at 1280×720, late ticks reported (not
latched) in simulation, and one address printed by ``haptwin up``.

One console for the module, started with the defaults (no ``--overrun``: the
simulation's default is report). Which browser, and what happens without one:
``tests/server/browser_env.py``. Screenshots go to ``test-output/browser/`` and the
ones the docs show to ``docs/img/``.
"""

import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tests.ports import free_port
from tests.server.test_browser import (
    ARGS,
    DOCS_IMG,
    OUT,
    SHOT_MS,
    TOKEN,
    _api,
    _clear_stop,
    chromium,
)

__all__ = ["chromium"]  # the module-scoped fixture, shared with tests/server/test_browser.py

LARGE = {"width": 1440, "height": 900}
SMALL = {"width": 1280, "height": 720}
CONSOLE_LINE = "haptwin console: http://"


@pytest.fixture(scope="module")
def started(tmp_path_factory):
    """``haptwin up`` with its defaults, once it answers: its address and its output."""
    data = tmp_path_factory.mktemp("tour-data")
    log_path = data / "haptwin-up.log"
    log = log_path.open("w")
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "haptwin.cli.main", "up", "--port", str(port)]
        + ["--view-port", str(free_port()), "--token", TOKEN, "--data", str(data)],
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + 300  # generous: the machine is shared and loaded
    while True:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5)
        except urllib.error.HTTPError:
            break  # 401 without the token: the server is up
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise RuntimeError(f"haptwin up did not start: {log_path.read_text()}") from None
            time.sleep(0.3)
    yield {"url": f"http://127.0.0.1:{port}", "log": log_path, "proc": proc}
    proc.terminate()
    proc.wait(15)
    log.close()


@pytest.fixture(scope="module")
def browser(chromium):
    from playwright.sync_api import sync_playwright

    OUT.mkdir(parents=True, exist_ok=True)
    DOCS_IMG.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=ARGS)
        yield browser
        browser.close()


@pytest.fixture
def open_page(started, browser):
    """``open_page(size, view=False)``: the console at ``size``, its 3D view on or off."""
    contexts = []

    def open_it(size, view=False):
        context = browser.new_context(viewport=size)
        contexts.append(context)
        context.add_init_script(
            f"localStorage.setItem('haptwin.view', '{'on' if view else 'off'}')"
        )
        page = context.new_page()
        page.set_default_timeout(180_000)  # software WebGL on a loaded machine: slow input
        page.goto(f"{started['url']}/?token={TOKEN}", wait_until="domcontentloaded")
        page.wait_for_selector("#connection.ok")
        page.wait_for_function("document.getElementById('t').textContent !== '?'")
        return page

    yield open_it
    for context in contexts:
        context.close()


def _ready(page, console) -> None:
    """The control process running (a loaded machine's late heartbeat may have ended it:
    restarted, as the page's banner does) and the arms reset and coupled."""
    if not _api(console, "GET", "/health")["control"]["alive"]:
        _api(console, "POST", "/control/restart")
    _clear_stop(page)


def _inside(box, size) -> bool:
    return (
        box is not None
        and box["x"] >= 0
        and box["y"] >= 0
        and box["x"] + box["width"] <= size["width"]
        and box["y"] + box["height"] <= size["height"]
    )


# -- a quiet first minute --------------------------------------------------------------


def test_up_prints_exactly_one_http_address(started):
    text = started["log"].read_text()
    assert text.count(CONSOLE_LINE) == 1, text
    addresses = re.findall(r"\b(?:https?|wss?)://\S+", text)
    assert len(addresses) == 1 and addresses[0].endswith(f"/?token={TOKEN}"), text
    assert "viser" not in text and "╭" not in text, text  # viser's banner is silenced


def _stall(pid: int, times: int = 20, stop_s: float = 0.003) -> None:
    """Make the control loop late: stop its process for a few ms, ``times`` times."""
    for _ in range(times):
        os.kill(pid, signal.SIGSTOP)
        time.sleep(stop_s)
        os.kill(pid, signal.SIGCONT)
        time.sleep(0.002)


@pytest.mark.browser
def test_forced_late_ticks_show_the_warning_and_do_not_latch(started, open_page):
    console = started["url"]
    page = open_page(LARGE)
    _ready(page, console)
    health = _api(console, "GET", "/health")
    assert health["control"]["overrun"] == "report"  # the simulation's default
    before = _api(console, "GET", "/state")["loop"]["late_ticks"]
    _stall(health["control"]["pid"])
    page.wait_for_function(
        f"live.last && live.last.loop.late_ticks >= {before + 10}", timeout=60_000
    )
    badge = page.locator("#late_badge")
    badge.wait_for(state="visible")
    shown = int(re.search(r"late ticks (\d+)", badge.inner_text()).group(1))
    assert shown >= before + 10
    assert "not latched" in badge.get_attribute("aria-label")
    assert _inside(badge.bounding_box(), LARGE)
    # Nothing latched: no stop, no banner, the loop runs on.
    page.wait_for_timeout(1000)
    assert _api(console, "GET", "/health")["latched"] in ([], {}, None)
    assert page.is_hidden("#stopped_banner")
    assert "STOPPED" not in page.inner_text("#faults")
    page.screenshot(path=str(OUT / "late_ticks.png"), timeout=SHOT_MS)


# -- results where they are looked for ---------------------------------------------------


@pytest.mark.browser
def test_trial_result_measures_with_units_and_links(started, open_page):
    console = started["url"]
    page = open_page(LARGE)
    _ready(page, console)
    page.click("#start")
    page.wait_for_selector("#trial_state.state-running", timeout=120_000)
    trial_id = int(page.inner_text("#trial_no"))
    try:  # the autopilot completes the task; a slow machine's trial is stopped instead
        page.wait_for_selector("#trial_state.state-completed", timeout=90_000)
    except Exception:  # noqa: BLE001 - playwright's timeout: stop it, an end all the same
        page.click("#stop")
    table = page.locator("#results_table")
    table.wait_for(timeout=180_000)
    rows = {
        tr.get_attribute("data-measure"): tr.inner_text() for tr in table.locator("tbody tr").all()
    }
    assert rows["time_s"].startswith("completion time [s]")
    assert rows["torque_error_nm"].startswith("torque error [N·m]")
    assert rows["energy_j"].startswith("energy [J]")
    assert "all" in table.inner_text() and "fine" in table.inner_text()
    more = page.inner_text(".results-more")
    assert re.search(r"max contact force [\d.]+ N\b", more), more
    assert " n " not in more and not re.search(r"force n\b", more)  # a unit, not a word
    # The clock shows the server's final time: the recorded completion time.
    out = _api(console, "GET", f"/trials/{trial_id}")
    recorded = out["measures"]["time_s"]
    assert page.inner_text("#trial_clock") == f"{recorded['all']:.2f}"
    cells = table.locator("tr[data-measure='time_s'] td").all_inner_texts()
    assert float(cells[0]) == pytest.approx(recorded["all"], abs=6e-3)
    assert float(cells[1]) + float(cells[2]) == pytest.approx(recorded["all"], abs=1.2e-2)
    # Links to the folder, the Parquet log and the .rrd, each served to this page.
    links = {
        a.inner_text(): a.get_attribute("href") for a in page.locator(".results-files a").all()
    }
    assert set(links) == {
        "folder",
        Path(out["files"]["parquet"]).name,
        Path(out["files"]["rrd"]).name,
    }
    assert any(name.endswith(".parquet") for name in links)
    assert any(name.endswith(".rrd") for name in links)
    for name, href in links.items():
        response = page.request.get(f"{console}{href}")
        assert response.status == 200, (name, href, response.status)
    assert out["folder"] in page.request.get(f"{console}{links['folder']}").text()
    assert Path(out["folder"]).name.split("-")[2] in ("none", "position", "torque")
    page.locator("#trial_panel").screenshot(
        path=str(DOCS_IMG / "trial-result.png"), timeout=SHOT_MS
    )


# -- the 3D view shows the task -----------------------------------------------------------


def _table_points(width: float, height: float) -> list[tuple[float, float]]:
    """Points [px] of the table top in a ``width`` × ``height`` frame of the view, as its
    default camera shows it (three.js: the field of view is vertical): 5 × 5 points on
    the table, corners pulled 5 % inwards."""
    from haptwin.server.scene_view import framed_points, table_corners
    from haptwin.server.view_camera import frame_points, image_coordinates
    from haptwin.sim.world import SimConfig, TwinWorld

    sim = SimConfig()
    fov = np.deg2rad(75.0)  # viser's default camera
    position, look_at = frame_points(framed_points(TwinWorld(sim), sim), fov)
    layout = sim.scene.layout
    corners = table_corners(layout)
    centre = corners.mean(axis=0)
    a, b = corners[2] - corners[0], corners[1] - corners[0]  # along x, along y
    grid = [
        corners[0] + (centre - corners[0]) * 0.1 + i * 0.9 * a + j * 0.9 * b
        for i in np.linspace(0, 1, 5)
        for j in np.linspace(0, 1, 5)
    ]
    uv, depth = image_coordinates(position, look_at, fov, np.array(grid))
    assert (depth > 0).all()
    return [(width / 2 + u * height / 2, height / 2 - v * height / 2) for u, v in uv]


@pytest.mark.browser
def test_view_not_covered_by_any_overlay(open_page):
    page = open_page(LARGE, view=True)
    page.wait_for_selector("#view[src]", state="attached")
    frame = page.frame_locator("#view")
    frame.locator("canvas").first.wait_for(state="visible", timeout=180_000)
    frame.locator("text=Connected").first.wait_for(timeout=180_000)
    page.wait_for_timeout(6000)  # the scene's meshes arrive and are drawn
    view = page.locator("#view").bounding_box()
    inner = page.locator("#view").element_handle().content_frame()
    width, height = inner.evaluate("[innerWidth, innerHeight]")
    points = _table_points(width, height)
    assert all(0 <= x <= width and 0 <= y <= height for x, y in points), points
    # The page lays nothing over the table: every point hits the view's frame.
    hits = page.evaluate(
        """([pts]) => pts.map(([x, y]) => document.elementFromPoint(x, y)?.id || '')""",
        [[[view["x"] + 1 + x, view["y"] + 1 + y] for x, y in points]],
    )
    assert set(hits) == {"view"}, hits
    # Nor does the frame (what takes no pointer, as viser's label layer, is not hit):
    # viser's panel is a minimised bar in a corner, its scene tree hidden.
    assert not frame.locator("text=Scene tree").first.is_visible()
    hit = inner.evaluate(
        """([pts]) => pts.map(([x, y]) => document.elementFromPoint(x, y)?.tagName || '')""",
        [[list(pt) for pt in points]],
    )
    assert set(hit) == {"CANVAS"}, hit
    page.screenshot(path=str(OUT / "view_not_covered.png"), timeout=SHOT_MS)
    page.screenshot(path=str(DOCS_IMG / "console-1440x900.png"), timeout=SHOT_MS)


# -- messages in view ----------------------------------------------------------------------


@pytest.mark.browser
@pytest.mark.parametrize("size", [LARGE, SMALL], ids=["1440x900", "1280x720"])
def test_message_in_viewport_for_a_refused_obstacle(open_page, size):
    page = open_page(size)
    page.locator("#ob_add").scroll_into_view_if_needed()
    page.fill("#ob_name", "far_away")
    page.fill("#ob_x", "2.0")
    page.fill("#ob_y", "0")
    page.click("#ob_add")
    message = page.locator("#messages .msg.error", has_text="Add obstacle refused")
    message.wait_for()
    assert _inside(message.bounding_box(), size), message.bounding_box()
    # The refused field is marked next to its control, with the reason under it.
    assert "refused" in page.get_attribute("#ob_x", "class")
    assert page.get_attribute("#ob_x", "aria-invalid") == "true"
    assert _inside(page.locator("#ob_refusal").bounding_box(), size)
    assert "refused" in page.inner_text("#ob_refusal")
    # The same refusal again is one line, counted.
    page.click("#ob_add")
    page.wait_for_function(
        "[...document.querySelectorAll('#messages .msg')].some((m) =>"
        " m.textContent.includes('Add obstacle refused') && m.textContent.includes('×2'))"
    )
    assert page.locator("#messages .msg.error", has_text="Add obstacle refused").count() == 1
    assert page.evaluate("document.documentElement.scrollWidth") <= size["width"]
    page.screenshot(path=str(OUT / f"message_{size['width']}.png"), timeout=SHOT_MS)
    if size == LARGE:
        page.screenshot(path=str(DOCS_IMG / "refusal.png"), timeout=SHOT_MS)
    page.click("#messages_clear")


# -- layout at 1280×720 and accessibility ------------------------------------------------


@pytest.mark.browser
def test_controls_at_1280_inside_the_viewport_labelled_and_focus_ringed(started, open_page):
    page = open_page(SMALL, view=True)
    _ready(page, started["url"])  # no STOPPED banner pushes the page down
    for control in ("#start", "#stop", "#reset", "#estop"):
        assert _inside(page.locator(control).bounding_box(), SMALL), control
    assert page.evaluate("document.documentElement.scrollWidth") <= SMALL["width"]
    # The obstacle table scrolls in its own box, which is on screen.
    box = page.locator(".obstacle-box").bounding_box()
    assert _inside(box, SMALL), box
    assert page.evaluate("getComputedStyle(document.querySelector('.obstacle-box')).overflowY") in (
        "auto",
        "scroll",
    )
    unlabelled = page.evaluate(
        """[...document.querySelectorAll('button, input, select, textarea')]
          .filter((el) => !el.getAttribute('aria-label')).map((el) => el.outerHTML.slice(0, 80))"""
    )
    assert unlabelled == []
    page.focus("#start")
    page.keyboard.press("Tab")  # from the keyboard: the ring shows where it is
    ring = page.evaluate(
        """(() => { const s = getComputedStyle(document.activeElement);
          return [document.activeElement.id, s.outlineStyle, s.outlineWidth]; })()"""
    )
    assert ring == ["stop", "solid", "2px"], ring
    # Plot legends give the latest value without a hover.
    page.wait_for_timeout(1500)
    legend = page.locator("#plot_error .u-legend .u-series").nth(1).inner_text()
    assert re.search(r"-?\d+\.\d{3}", legend), legend
    page.frame_locator("#view").locator("canvas").first.wait_for(timeout=180_000)
    page.wait_for_timeout(4000)
    page.screenshot(path=str(DOCS_IMG / "console-1280x720.png"), timeout=SHOT_MS)
