"""The console in a real browser: headless Chromium driven by Playwright.

Which browser, and what happens without one: ``tests/server/browser_env.py``.
Screenshots go to ``test-output/browser/``.
"""

import json
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from haptwin.study.db import Database
from haptwin.study.service import StudyService
from tests.ports import free_port
from tests.server.browser_env import require_chromium

pytestmark = pytest.mark.browser

TOKEN = "browser-test-token"
OUT = Path(__file__).resolve().parents[2] / "test-output" / "browser"
#: The screenshots the docs show (the console tour, running a study), made anew each run.
DOCS_IMG = Path(__file__).resolve().parents[2] / "docs" / "img"


@pytest.fixture(scope="module")
def chromium() -> str:
    """The path of a Chromium to drive, or a skip (a failure under HAPTWIN_REQUIRE_BROWSER=1)."""
    return require_chromium()


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("console-data")


def _start_console(data_dir: Path, port: int, view_port: int, log) -> subprocess.Popen:
    """``haptwin up`` on ``port`` (its 3D view on ``view_port``), once it answers."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "haptwin.cli.main",
            "up",
            "--port",
            str(port),
            "--view-port",
            str(view_port),
            "--token",
            TOKEN,
            "--overrun",
            "report",
            "--data",
            str(data_dir),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 300  # generous: the machine is shared and loaded
    while True:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5)
        except urllib.error.HTTPError:
            return proc  # 401 without the token: the server is up
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise RuntimeError(f"haptwin up did not start: see {log.name}") from None
            time.sleep(0.3)


@pytest.fixture(scope="module")
def console(data_dir, chromium):
    log = (data_dir / "haptwin-up.log").open("w")
    port = free_port()
    proc = _start_console(data_dir, port, free_port(), log)
    yield f"http://127.0.0.1:{port}"
    proc.terminate()
    proc.wait(15)
    log.close()


ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]
SIZE = {"width": 1600, "height": 1000}
SHOT_MS = 240_000  # a screenshot waits for a frame of the software-rendered 3D view


@pytest.fixture(scope="module")
def browser(chromium):
    from playwright.sync_api import sync_playwright

    OUT.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=ARGS)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def page(console, browser):
    """The console with its 3D view, as an experimenter opens it."""
    page = browser.new_page(viewport=SIZE)
    page.set_default_timeout(180_000)  # software WebGL on a loaded machine: slow input
    page.goto(f"{console}/?token={TOKEN}", wait_until="domcontentloaded")
    yield page
    page.close()


@pytest.fixture
def bare(console, browser):
    """A fresh console page with the 3D view switched off; route its requests before
    calling ``open()``."""
    context = browser.new_context(viewport=SIZE)
    context.add_init_script("localStorage.setItem('haptwin.view', 'off')")
    page = context.new_page()
    page.set_default_timeout(120_000)  # generous: the machine is shared and loaded

    def open_page():
        page.goto(f"{console}/?token={TOKEN}", wait_until="domcontentloaded")
        page.wait_for_selector("#connection.ok")
        page.wait_for_function("document.getElementById('t').textContent !== '?'")
        return page

    page.open = open_page
    yield page
    context.close()


def _api(console, method, path, body=None):
    request = urllib.request.Request(
        f"{console}/api{path}",
        method=method,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
    )
    with urllib.request.urlopen(request) as response:
        return json.loads(response.read())


def _clear_stop(page):
    """Reset, and wait for the arms to be clear and coupled. A reset while the master
    still moves (an earlier test's hand target) fails its align phase and latches
    ``startup``, as on a real pair; then the next reset, from where it came to rest,
    aligns."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    page.wait_for_selector("#connection.ok")
    for attempt in range(3):
        # The banner may not be up yet when the page has just opened: reset unconditionally.
        page.evaluate("api('POST', '/reset')")
        try:
            page.wait_for_selector("#faults.ok", timeout=40_000)
            return
        except PlaywrightTimeout:
            print(f"after reset {attempt + 1}: {page.inner_text('#faults')}")
    page.wait_for_selector("#faults.ok")


def test_plots_pause_hide_a_joint_and_give_a_csv(bare):
    page = bare.open()
    page.wait_for_timeout(2000)
    page.click("#plots_pause")
    grab = "document.querySelector('#plot_master canvas').toDataURL()"
    frozen = page.evaluate(grab)
    page.wait_for_timeout(1500)
    assert page.evaluate(grab) == frozen  # paused: the picture holds
    legend = page.locator("#plot_master .u-legend .u-series", has_text="τm3")
    legend.click()
    assert "u-off" in legend.get_attribute("class")  # joint 3 hidden
    with page.expect_download() as download:
        page.click("#plots_csv")
    csv = Path(download.value.path()).read_text().splitlines()
    head = csv[0].split(",")
    assert head[0] == "t_s" and "master.τm7[N·m]" in head and "lateness.lateness[µs]" in head
    rows = [list(map(float, line.split(","))) for line in csv[1:]]
    assert len(rows) > 10 and all(len(r) == len(head) for r in rows)
    assert all(b[0] > a[0] for a, b in zip(rows, rows[1:], strict=False))  # time runs on
    page.click("#plots_pause")
    page.wait_for_timeout(1500)
    assert page.evaluate(grab) != frozen
    page.screenshot(path=str(OUT / "plots.png"), timeout=SHOT_MS)


def test_switching_condition_from_the_page(bare):
    page = bare.open()
    page.click("#condition button[data-c='position']")
    page.wait_for_selector("#condition button.active[data-c='position']")
    page.click("#condition button[data-c='torque']")
    page.wait_for_selector("#condition button.active[data-c='torque']")


def test_the_obstacle_table_follows_the_stream_and_a_refused_edit_reverts(bare, console):
    page = bare.open()
    page.fill("#ob_name", "browser_post")
    page.fill("#ob_x", "0.40")
    page.fill("#ob_y", "0.12")
    page.click("#ob_add")
    page.wait_for_selector("#obstacles td:text('browser_post')")
    # Moved elsewhere (as a drag in the 3D view does): the table shows it, rounded,
    # without a reload.
    _api(console, "PUT", "/obstacles/browser_post", {"x": 0.4212345, "y": 0.13})
    row = page.locator("#obstacles tr", has_text="browser_post")
    page.wait_for_function(
        "document.querySelector('#obstacles tr[data-name=browser_post] input').value === '0.421'"
    )
    # A refused position says why in plain words, stays, and the inputs go back.
    row.locator("input").nth(0).fill("0.50")
    row.locator("input").nth(1).fill("0.30")
    row.locator("button", has_text="apply").click()
    page.wait_for_selector("#messages .msg.error:has-text('overlaps the finish_hole')")
    page.wait_for_function(
        "document.querySelector('#obstacles tr[data-name=browser_post] input').value === '0.421'"
    )
    assert row.locator("input").nth(1).input_value() == "0.13"
    # Each axis within ±0.7 m, but 0.76 m from the base: outside the reachable band.
    row.locator("input").nth(0).fill("0.65")
    row.locator("input").nth(1).fill("0.40")
    row.locator("button", has_text="apply").click()
    page.wait_for_selector("#messages .msg:has-text('outside the table')")
    row.locator("input").nth(0).fill("0.95")  # beyond the axis range: the schema says so
    row.locator("button", has_text="apply").click()
    page.wait_for_selector("#messages .msg:has-text('x must be at most 0.7')")
    row.locator("input").nth(2).fill("0.5")
    row.locator("button", has_text="apply").click()
    page.wait_for_selector("#messages .msg:has-text('radius r must be at most 0.1')")
    assert "loc" not in page.inner_text("#messages")  # no raw validation JSON
    page.screenshot(path=str(OUT / "obstacle.png"), timeout=SHOT_MS)


def test_messages_stay_until_dismissed_and_never_widen_the_grid(bare):
    page = bare.open()
    boxes = (
        "[...document.querySelectorAll('main.grid > .panel')]"
        ".map((p) => p.getBoundingClientRect().width)"
    )
    widths = page.evaluate(boxes)
    page.fill("#gain", "500")
    page.click("#fixture_apply")
    message = page.locator("#messages .msg", has_text="gain k must be at most")
    message.wait_for()
    for _ in range(3):  # successful calls and the health poll do not clear it
        page.click("#condition button[data-c='position']")
        page.click("#condition button[data-c='torque']")
        page.wait_for_timeout(1500)
    assert message.is_visible()
    long = "x" * 400
    page.evaluate(f"say('Test message {long}')")
    assert page.evaluate(boxes) == widths
    assert page.evaluate("document.documentElement.scrollWidth") <= SIZE["width"]
    page.screenshot(path=str(OUT / "messages.png"), timeout=SHOT_MS)
    message.locator(".dismiss").click()
    message.wait_for(state="detached")


def test_the_network_link_panel_sets_the_link_and_shows_what_the_sides_measure(bare, console):
    page = bare.open()
    try:
        page.fill("#link_delay", "40")
        page.select_option("#link_passivity", "tdpa")
        page.click("#link_apply")
        page.locator("#messages .msg", has_text="Link: 40 ms delay").wait_for()
        page.wait_for_function(
            "document.getElementById('link_measured').textContent"
            ".includes('measured delay: master 40.0 ms · slave 40.0 ms')"
        )
        # the network link's refusals: none in simulation (a real link's ends count them)
        assert "refused: master 0 · slave 0" in page.text_content("#link_measured")
        assert _api(console, "GET", "/link")["settings"]["passivity"] == "tdpa"
        page.screenshot(path=str(OUT / "link_panel.png"), timeout=SHOT_MS)
        page.fill("#link_loss", "0.9")  # past the bound: refused in plain words, nothing changes
        page.click("#link_apply")
        page.locator("#messages .msg", has_text="loss must be at most 0.5").wait_for()
        assert _api(console, "GET", "/link")["settings"]["loss"] == 0.0
    finally:
        _api(console, "PUT", "/link", {})
    _clear_stop(page)


def test_every_api_call_carries_the_console_header(bare):
    seen = []
    bare.on("request", lambda r: seen.append(r) if "/api/" in r.url else None)
    page = bare.open()
    page.click("#condition button[data-c='torque']")
    page.wait_for_timeout(1000)
    writes = [r for r in seen if r.method == "PUT"]
    assert writes and all(r.headers.get("x-haptwin-client") == "console" for r in seen)


def test_an_unreachable_server_is_said_on_estop_and_start(bare):
    page = bare.open()
    _clear_stop(page)
    page.route("**/api/estop", lambda route: route.abort())
    page.route("**/api/trials", lambda route: route.abort())
    page.click("#estop")
    page.wait_for_selector("#messages .msg.error:has-text('E-STOP NOT CONFIRMED')")
    assert "cannot be reached" in page.inner_text("#messages")
    # The e-stop never reached the server, so nothing is latched by it; an overrun of
    # this loaded machine may have latched a stop meanwhile, which disables "start".
    _clear_stop(page)
    page.click("#start")
    page.wait_for_selector("#messages .msg.error:has-text('Start trial not sent')")
    page.route("**/api/health", lambda route: route.abort())
    page.wait_for_selector("#unreachable_banner:not([hidden])")
    page.wait_for_selector("body.stale")
    page.screenshot(path=str(OUT / "unreachable.png"), timeout=SHOT_MS)


def test_a_silent_stream_marks_the_badges_stale(bare):
    state = {"forward": True}

    def relay(ws):
        server = ws.connect_to_server()
        server.on_message(lambda m: ws.send(m) if state["forward"] else None)

    bare.route_web_socket("**/api/stream", relay)
    page = bare.open()
    page.wait_for_selector("#control.ok")
    state["forward"] = False
    page.wait_for_selector("body.stale")
    page.wait_for_selector("#connection:has-text('stale')")
    assert "(stale)" in page.evaluate(
        "getComputedStyle(document.getElementById('control'), '::after').content"
    )
    page.screenshot(path=str(OUT / "stale.png"), timeout=SHOT_MS)
    state["forward"] = True
    page.wait_for_selector("#connection:has-text('connected')")
    assert not page.evaluate("document.body.classList.contains('stale')")


def test_a_start_refused_while_latched_says_reset_first(bare):
    """The API contract: start-trial answers 409 with what latched while a stop is latched."""
    page = bare.open()
    _clear_stop(page)
    body = json.dumps({"detail": "estop latched — reset first", "latched": ["estop"]})
    page.route(
        "**/api/trials",
        lambda route: route.fulfill(status=409, body=body, content_type="application/json"),
    )
    page.click("#start")
    said = "Start trial refused: the arms are stopped (estop latched): press reset first"
    page.wait_for_selector(f"#messages .msg:has-text('{said}')")


def test_the_autopilot_switch_and_the_trial_panel(bare):
    page = bare.open()
    _clear_stop(page)
    page.click("#start")
    page.wait_for_selector("#messages .msg.info:has-text('armed')")
    page.wait_for_function("document.getElementById('trial_no').textContent !== '–'")
    page.wait_for_selector("#trial_state.state-armed, #trial_state.state-running")
    assert page.inner_text("#trial_limit") == "180"
    page.wait_for_selector("#driver button.active[data-a='true']")
    page.wait_for_selector("#trial_state.state-running", timeout=120_000)
    page.wait_for_function("parseFloat(document.getElementById('trial_clock').textContent) > 0.5")
    assert page.inner_text("#trial_phase") not in ("–", "ended")
    page.screenshot(path=str(OUT / "trial.png"), timeout=SHOT_MS)
    page.click("#driver button[data-a='false']")
    page.wait_for_selector("#driver button.active[data-a='false']")
    page.click("#stop")
    page.wait_for_selector("#trial_state.state-aborted")
    page.wait_for_selector("#trial_measures:has-text('aborted')", timeout=60_000)


def test_the_task_layout_is_registered_at_the_peg_tip_from_the_page(bare, data_dir):
    page = bare.open()
    # A reset leaves the arms where the earlier tests left them (they align there); a
    # trial's start places the peg in the start hole. The hand then holds it there.
    _clear_stop(page)
    page.evaluate(
        "api('POST', '/trials', {autopilot: false})"
        ".then(() => api('POST', '/trials/current/stop', {reason: 'peg placed for registration'}))"
    )
    page.wait_for_selector("#trial_state.state-aborted")
    page.wait_for_selector("#faults.ok")  # aligned and coupled
    page.wait_for_timeout(500)
    page.click("#register button[data-p='start_hole']")
    page.wait_for_selector("#messages .msg.info:has-text('start hole registered at the peg tip')")
    assert "next start" in page.inner_text("#messages")
    page.screenshot(path=str(OUT / "registered.png"), timeout=SHOT_MS)
    saved = json.loads((data_dir / "layout.json").read_text())
    assert np.hypot(*(np.array(saved["start_hole"]["xy"]) - (0.50, -0.30))) < 0.003, saved
    # What the layout refuses is said in the messages and saves nothing.
    page.route(
        "**/api/layout/register",
        lambda route: route.continue_(post_data=json.dumps({"point": "shelf"})),
    )
    page.click("#register button[data-p='table']")
    page.wait_for_selector("#messages .msg:has-text('Register refused')")
    assert json.loads((data_dir / "layout.json").read_text()) == saved


def test_estop_latches_visibly_greys_controls_and_the_banner_resets(bare):
    page = bare.open()
    _clear_stop(page)
    page.click("#estop")
    page.wait_for_selector("#estop.latched")
    page.wait_for_selector("#messages .msg.info:has-text('E-STOP took effect')")
    assert "estop" in page.inner_text("#faults")
    page.wait_for_selector("#stopped_banner:not([hidden])")
    assert "estop" in page.inner_text("#stopped_banner")
    assert "E-STOP was pressed" in page.inner_text("#stopped_detail")
    for control in ("#start", "#driver button[data-a='true']", "#driver button[data-a='false']"):
        assert page.is_disabled(control)
    page.screenshot(path=str(OUT / "estop.png"), timeout=SHOT_MS)
    page.click("#banner_reset")
    page.wait_for_selector("#faults.ok")
    page.wait_for_selector("#stopped_banner[hidden]", state="attached")
    assert not page.is_disabled("#start")


def test_a_lost_control_process_shows_a_banner_that_restarts_it(bare):
    health = {"ok": False, "control": {"alive": False, "reason": "heartbeat lost for 3 s"}}
    health["storage"] = {"ok": False, "error": "disk full: /data/trials"}
    restarts = []
    bare.route(
        "**/api/health",
        lambda route: route.fulfill(json=health),
    )
    bare.route(
        "**/api/control/restart",
        lambda route: (restarts.append(route.request), route.fulfill(json={"ok": True}))[1],
    )
    page = bare.open()
    page.wait_for_selector("#control_banner:not([hidden])")
    assert "heartbeat lost for 3 s" in page.inner_text("#control_banner")
    page.wait_for_selector("#storage_banner:not([hidden])")
    assert "disk full" in page.inner_text("#storage_banner")
    page.screenshot(path=str(OUT / "control_lost.png"), timeout=SHOT_MS)
    page.click("#control_restart")
    page.wait_for_selector("#messages .msg.info:has-text('new control process')")
    assert len(restarts) == 1 and restarts[0].method == "POST"
    health.update(ok=True, control={"alive": True, "reason": ""}, storage={"ok": True, "error": ""})
    page.wait_for_selector("#control_banner[hidden]", state="attached")
    page.wait_for_selector("#storage_banner[hidden]", state="attached")


def test_the_favicon_is_served(console):
    with urllib.request.urlopen(f"{console}/favicon.ico") as response:
        assert response.headers["content-type"].startswith("image/svg+xml")
        assert b"<svg" in response.read()


def test_the_tlx_form_after_a_condition_block_and_its_refusal_cleared_by_a_save(
    bare, console, data_dir
):
    page = bare.open()
    study = _api(console, "POST", "/studies", {"name": "browser", "trials_per_condition": 1})
    person = _api(console, "POST", f"/studies/{study['id']}/participants", {"code": "B01"})
    # The block's one trial is finished in the database the console uses (running a
    # trial in the browser is the autopilot test's job): its TLX is now due.
    service = StudyService(Database(data_dir))
    trial = service.next_trial(person["id"])
    service.transition(trial["id"], "armed")
    service.finish(trial["id"], "completed", "completed", ran=True)
    block = trial["condition"]
    study_page = page
    study_page.goto(f"{console}/study")
    button = study_page.locator(f"button.tlx-open[data-condition='{block}']")
    button.wait_for(timeout=30_000)
    button.click()
    sliders = study_page.locator("#tlx_form input[type=range]")
    assert sliders.count() == 6
    points = {
        "mental": 4,
        "physical": 20,
        "temporal": 0,
        "performance": 7,
        "effort": 13,
        "frustration": 10,
    }
    # An untouched scale has no answer: the form is not saved and says which.
    study_page.click("#tlx_submit")
    study_page.wait_for_selector("#messages .msg:has-text('answer every scale first')")
    assert "frustration" in study_page.inner_text("#messages")
    assert study_page.locator("#tlx_form output").first.inner_text() == "–"
    for key, point in points.items():
        study_page.eval_on_selector(
            f"#tlx_form input[name={key}]",
            "(el, v) => { el.value = v; el.dispatchEvent(new Event('input')); }",
            point,
        )
    assert study_page.locator("#tlx_form output").nth(1).inner_text() == "100"
    study_page.screenshot(path=str(OUT / "tlx_form.png"), full_page=True, timeout=SHOT_MS)
    study_page.screenshot(path=str(DOCS_IMG / "study-tlx-form.png"), timeout=SHOT_MS)
    study_page.click("#tlx_submit")
    study_page.wait_for_selector("#tlx_panel[hidden]", state="attached", timeout=30_000)
    # The save succeeded: its earlier refusal is out of date and gone, and the save is
    # confirmed in its place.
    study_page.wait_for_selector("#messages .msg.info:has-text('TLX saved for B01')")
    assert "TLX form not saved" not in study_page.inner_text("#messages")
    stored = _api(console, "GET", f"/participants/{person['id']}/tlx")
    assert stored["due"] == []
    (answer,) = stored["answered"]
    assert {k: answer[k] for k in points} == {k: 5.0 * v for k, v in points.items()}
    assert answer["raw"] == pytest.approx(5.0 * sum(points.values()) / 6)
    study_page.wait_for_selector("#trials tbody tr", timeout=30_000)
    study_page.screenshot(path=str(OUT / "study.png"), full_page=True, timeout=SHOT_MS)


def test_a_study_trial_shows_who_and_what_and_locks_its_design(bare, console):
    page = bare.open()
    _clear_stop(page)
    study = _api(console, "POST", "/studies", {"name": "panel", "trials_per_condition": 2})
    person = _api(console, "POST", f"/studies/{study['id']}/participants", {"code": "P07"})
    trial = _api(
        console,
        "POST",
        f"/participants/{person['id']}/next-trial",
        {"autopilot": True, "max_time_s": 95.0},
    )
    page.wait_for_selector("#trial_study:has-text('P07')")
    # The limit this trial runs with, from the control process's trial status.
    page.wait_for_selector("#trial_limit:text-is('95')")
    shown = page.inner_text("#trial_study")
    assert f"{trial['condition']} · repetition {trial['repetition']}" in shown
    assert page.inner_text("#trial_no") == str(trial["control_trial_id"])
    for control in ("#condition button[data-c='none']", "#w_real", "#gain", "#ob_add"):
        assert page.is_disabled(control)
    page.screenshot(path=str(OUT / "study_trial.png"), timeout=SHOT_MS)
    _api(console, "POST", f"/study-trials/{trial['id']}/abort", {"reason": "test over"})
    page.wait_for_selector("#trial_state.state-aborted")
    assert not page.is_disabled("#condition button[data-c='none']")


def _set_hidden(page, hidden: bool) -> None:
    """What the browser does when the tab is hidden or shown again."""
    page.evaluate(
        """(h) => {
          Object.defineProperty(document, "hidden", { configurable: true, get: () => h });
          Object.defineProperty(document, "visibilityState",
            { configurable: true, get: () => (h ? "hidden" : "visible") });
          document.dispatchEvent(new Event("visibilitychange"));
        }""",
        hidden,
    )


def _wait_for(predicate, timeout=20.0):
    deadline = time.monotonic() + timeout
    while not (got := predicate()) and time.monotonic() < deadline:
        time.sleep(0.2)
    return got


def test_a_hidden_tab_stops_the_3d_view_posing(bare, console):
    page = bare.open()
    _clear_stop(page)
    _api(console, "PUT", "/autopilot", {"on": False})
    assert _wait_for(lambda: _api(console, "GET", "/view")["pages"]["visible"] >= 1)
    _set_hidden(page, True)
    assert _wait_for(lambda: _api(console, "GET", "/view")["pages"]["visible"] == 0)
    before = _api(console, "GET", "/view")
    x0 = _api(console, "GET", "/state")["master"]["x"]
    _api(console, "PUT", "/hand", {"x": x0[0], "y": x0[1], "z": x0[2] + 0.05})
    time.sleep(2.0)  # the master moves 5 cm: nothing is posed
    hidden = _api(console, "GET", "/view")
    assert _api(console, "GET", "/state")["master"]["x"][2] > x0[2] + 0.02
    assert hidden["frames_posed"] == before["frames_posed"]
    assert hidden["frames_unwatched"] > before["frames_unwatched"]
    _set_hidden(page, False)
    assert _wait_for(lambda: _api(console, "GET", "/view")["frames_posed"] > hidden["frames_posed"])
    _api(console, "PUT", "/hand", {"x": x0[0], "y": x0[1], "z": x0[2]})
    # back where it was before the next test resets
    assert _wait_for(lambda: abs(_api(console, "GET", "/state")["master"]["x"][2] - x0[2]) < 0.01)


def test_plots_autoscale_zoom_and_give_values_on_hover(bare):
    page = bare.open()
    _clear_stop(page)
    page.wait_for_timeout(3000)
    ranges = """(i) => { const { chart, data } = plots.items[i];
      const ys = data.slice(1).flat().filter((v) => v != null), ts = data[0];
      return { y: [chart.scales.y.min, chart.scales.y.max],
               data: [Math.min(...ys), Math.max(...ys)],
               x: [chart.scales.x.min, chart.scales.x.max], t: [ts[0], ts[ts.length - 1]] }; }"""
    varying = 0
    for i, name in enumerate(("error", "master", "slave", "channels", "lateness")):
        r = page.evaluate(ranges, i)
        print(f"plot {name}: {r}")
        low, high = r["y"]
        assert low <= r["data"][0] and high >= r["data"][1], (name, r)  # all data in view
        span = r["data"][1] - r["data"][0]
        if span > 0:
            varying += 1
            assert high - low <= 3 * span + 0.2 * max(abs(low), abs(high)), (name, r)
        else:  # a constant (a zero command): ±1 around it
            assert (low, high) == (r["data"][0] - 1, r["data"][0] + 1), (name, r)
    assert varying >= 3
    # Drag across the master's plot: it zooms on that stretch and holds still.
    box = page.locator("#plot_master .u-over").bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 0.3 * box["width"], y)
    page.mouse.down()
    page.mouse.move(box["x"] + 0.6 * box["width"], y, steps=6)
    page.mouse.up()
    zoomed = page.evaluate(ranges, 1)
    assert page.evaluate("plots.paused")
    full = zoomed["t"][1] - zoomed["t"][0]
    assert zoomed["x"][1] - zoomed["x"][0] < 0.5 * full, zoomed
    # Values on hover: the legend gives the time and each joint's torque under the cursor.
    page.mouse.move(box["x"] + 0.45 * box["width"], y)
    values = page.locator("#plot_master .u-legend .u-series .u-value").all_inner_texts()
    assert len(values) == 8 and all(v != "–" for v in values), values
    float(values[0]), float(values[1])  # t [s], τm1 [N·m]
    page.screenshot(path=str(OUT / "plots_zoomed.png"), timeout=SHOT_MS)
    page.dblclick("#plot_master .u-over")  # unzoom and go on
    assert not page.evaluate("plots.paused")


def test_the_overrun_banner_says_what_it_means_and_how_to_clear_it(bare):
    page = bare.open()
    # What the page shows for a latched overrun, from the stream's own message (the
    # console runs with overrun "report", so its loop never latches one).
    page.evaluate(
        """() => { live.ws.onmessage = null;  // this message stays on screen
          const m = structuredClone(live.last);
          m.faults.master = ["overrun"]; m.faults.slave = ["overrun"];
          m.loop.lateness_us = 812.4; m.loop.late_ticks = 14; m.loop.missed_ticks = 3;
          show(m); }"""
    )
    banner = page.inner_text("#stopped_banner")
    assert "overrun: the control loop ran late" in banner
    assert "Lateness now 812 µs, late ticks (over 500 µs) 14, missed deadlines 3" in banner
    assert "until you press reset" in banner
    assert "STOPPED" in page.inner_text("#faults")
    page.screenshot(path=str(OUT / "overrun.png"), timeout=SHOT_MS)


def test_a_long_obstacle_table_stays_inside_its_panel(bare, console):
    page = bare.open()
    _clear_stop(page)
    widths = (
        "[...document.querySelectorAll('main.grid > .panel')]"
        ".map((p) => p.getBoundingClientRect().width)"
    )
    before = page.evaluate(widths)
    added = []
    for k, (x, y) in enumerate(((0.40, 0.12), (0.55, 0.16), (0.35, 0.18), (0.58, -0.20))):
        name = f"a_very_long_obstacle_name_number_{k}_xxxxx"[:40]
        try:
            _api(console, "POST", "/obstacles", {"name": name, "x": x, "y": y})
            added.append(name)
        except urllib.error.HTTPError:
            pass  # a spot another obstacle holds
    try:
        assert added
        page.wait_for_selector(f"#obstacles td:has-text('{added[-1][:20]}')")
        assert page.evaluate(widths) == before  # the grid did not reflow
        assert page.evaluate("document.documentElement.scrollWidth") <= SIZE["width"]
        table = page.locator("#obstacles").bounding_box()
        panel = (
            page.locator("#obstacles")
            .locator("xpath=ancestor::*[contains(@class,'panel')][1]")
            .bounding_box()
        )
        assert table["x"] + table["width"] <= panel["x"] + panel["width"] + 1
        page.screenshot(path=str(OUT / "obstacles_long.png"), timeout=SHOT_MS)
    finally:
        for name in added:
            _api(console, "DELETE", f"/obstacles/{name}")


def test_the_study_page_shows_a_trial_live_and_aborts_it(bare, console):
    page = bare.open()
    _clear_stop(page)
    study = _api(console, "POST", "/studies", {"name": "live", "trials_per_condition": 1})
    person = _api(console, "POST", f"/studies/{study['id']}/participants", {"code": "L01"})
    trial = _api(console, "POST", f"/participants/{person['id']}/next-trial", {"autopilot": True})
    page.goto(f"{console}/study")
    page.wait_for_selector(f"#study option[value='{study['id']}']", state="attached")
    page.select_option("#study", str(study["id"]))
    first = page.locator(f"td:first-child:text-is('{trial['id']}')")
    row = page.locator("#trials tbody tr").filter(has=first)
    row.locator("td.status-armed, td.status-running").wait_for(timeout=60_000)
    # The autopilot lifts the peg: the row and the badge say running, the recorder records.
    row.locator("td.status-running").wait_for(timeout=90_000)
    page.wait_for_selector(f"#live:has-text('console trial {trial['control_trial_id']}: running')")
    page.wait_for_selector(
        f"#recorder:has-text('recording console trial {trial['control_trial_id']}')"
    )
    page.screenshot(path=str(OUT / "study_live.png"), full_page=True, timeout=SHOT_MS)
    row.locator("button.abort").click()
    row.locator("td.status-aborted").wait_for(timeout=60_000)
    assert "aborted from the study page" in row.inner_text()


# -- the console with its 3D view open: last, since software WebGL keeps a 2-core machine
# busy for as long as the page is open, and the tests above need a quiet control loop.


def _camera_pixels(page):
    import io

    from PIL import Image

    png = page.locator("#camera").screenshot(timeout=60_000)
    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)


def test_the_participant_screen_shows_the_slave_s_camera_and_follows_the_slave(console, browser):
    """``/participant``: the slave's workspace from a fixed camera (MuJoCo's offscreen
    renderer), with its key only; the console says its frame rate and latency."""
    status = _api(console, "GET", "/participant")
    context = browser.new_context(viewport={"width": 800, "height": 600})
    page = context.new_page()
    page.set_default_timeout(120_000)
    x = None
    try:
        page.goto(f"{console}{status['url']}", wait_until="domcontentloaded")

        def started() -> bool:  # the page's first request starts the camera
            camera = _api(console, "GET", "/participant")
            return bool(camera["backend"] or camera["error"])

        assert _wait_for(started, 120)
        error = _api(console, "GET", "/participant")["error"]
        if error and not os.environ.get("HAPTWIN_REQUIRE_BROWSER"):
            pytest.skip(f"{error}; CI installs them (HAPTWIN_REQUIRE_BROWSER=1 requires them)")
        assert not error, error
        page.wait_for_function("window.participantFrames >= 3", timeout=120_000)
        before = _camera_pixels(page)
        assert before.std() > 10, before.std()  # a picture, not a blank
        _api(console, "PUT", "/autopilot", {"on": False})
        _api(console, "POST", "/reset")
        assert _wait_for(lambda: _api(console, "GET", "/state")["phase"]["slave"] == "coupled", 60)
        x = _api(console, "GET", "/state")["master"]["x"]
        _api(console, "PUT", "/hand", {"x": x[0], "y": x[1], "z": x[2] + 0.12})
        assert _wait_for(lambda: _api(console, "GET", "/state")["slave"]["x"][2] > x[2] + 0.06, 30)
        shown = page.evaluate("window.participantFrames")
        page.wait_for_function(f"window.participantFrames >= {shown + 3}")
        after = _camera_pixels(page)
        moved = int((np.abs(after - before) > 40).sum())
        page.screenshot(path=str(OUT / "participant_screen.png"))
        assert moved > 500, moved  # the slave rose in the picture
        watched = _api(console, "GET", "/participant")
        assert watched["watched"] and watched["fps"] > 2, watched
        assert watched["latency_ms"] >= watched["delay_ms"] >= 0.0
        # the page without its key shows nothing
        assert page.goto(f"{console}/participant").status == 401
    finally:
        if x is not None:
            _api(console, "PUT", "/hand", {"x": x[0], "y": x[1], "z": x[2]})
        context.close()


def test_the_page_opens_with_the_token_and_streams(page):
    assert "token" not in page.url  # the redirect took it out of the address
    page.wait_for_selector("#connection.ok")
    page.wait_for_function("document.getElementById('t').textContent !== '?'")
    t0 = float(page.inner_text("#t"))
    page.wait_for_function(f"parseFloat(document.getElementById('t').textContent) > {t0 + 0.5}")
    assert page.evaluate("document.documentElement.scrollWidth") <= SIZE["width"]
    page.screenshot(path=str(OUT / "console.png"), timeout=SHOT_MS)


def _oopif_urls(browser) -> list[str]:
    """The addresses of the frames Chromium runs out of process (its own renderer)."""
    cdp = browser.new_browser_cdp_session()
    try:
        targets = cdp.send("Target.getTargets")["targetInfos"]
    finally:
        cdp.detach()
    return [t["url"] for t in targets if t["type"] == "iframe"]


def test_the_3d_view_draws_a_canvas_in_its_own_process_without_viser_panel(page, browser):
    # Framed from the partner loopback name, with the view key (not the token) in the
    # fragment, which the frame takes out of its address at once.
    port = page.url.split(":")[2].split("/")[0]
    page.wait_for_selector("#view[src]", state="attached")  # the page's script frames it
    src = page.get_attribute("#view", "src")
    assert src.startswith(f"http://localhost:{port}/view/#key=") and TOKEN not in src
    frame = page.frame_locator("#view")
    frame.locator("canvas").first.wait_for(state="visible", timeout=120_000)
    # viser's own panel is a minimised bar ("Connected") until asked for: its scene tree
    # and Save Canvas show only then; the scene takes the frame's whole width.
    frame.locator("text=Connected").first.wait_for(timeout=120_000)
    tree = frame.locator("text=Scene tree").first
    assert not tree.is_visible()
    scene = frame.locator("canvas").first.bounding_box()
    framed = page.locator("#view").bounding_box()
    assert scene["width"] >= 0.95 * framed["width"], (scene, framed)
    page.check("#viser_panel")
    tree.wait_for(state="visible", timeout=120_000)
    page.uncheck("#viser_panel")
    tree.wait_for(state="hidden", timeout=120_000)
    # Another site: Chromium's site isolation draws it in a renderer of its own.
    isolated = _oopif_urls(browser)
    print(f"out-of-process frames: {isolated}")
    assert any(u.startswith(f"http://localhost:{port}/view/") for u in isolated)
    assert all(TOKEN not in u for u in isolated)
    time.sleep(2.0)
    page.screenshot(path=str(OUT / "view.png"), timeout=SHOT_MS)


def _view_frame(page):
    """The 3D view's frame, once its scene is drawn."""
    page.wait_for_selector("#view[src]", state="attached")
    page.frame_locator("#view").locator("canvas").first.wait_for(timeout=180_000)
    return page.locator("#view").element_handle().content_frame()


_COUNT_FRAMES = """() => new Promise((done) => { let n = 0; const t0 = performance.now();
  const tick = () => { n += 1;
    if (performance.now() - t0 < 3000) requestAnimationFrame(tick);
    else done(n / ((performance.now() - t0) / 1000)); };
  requestAnimationFrame(tick); })"""


def test_the_view_caps_its_frame_rate(page, browser):
    # (Its labels are drawn in WebGL, not as page text: tests/server/test_scene_view.py.)
    throttle = (Path(__file__).parents[2] / "haptwin" / "web" / "view-throttle.js").read_text()
    blank = browser.new_page()
    try:
        native = blank.evaluate(_COUNT_FRAMES)
        blank.set_content(f"<script>{throttle}</script>")  # as the view's page runs it first
        capped = blank.evaluate(_COUNT_FRAMES)
    finally:
        blank.close()
    in_view = _view_frame(page).evaluate(_COUNT_FRAMES)
    print(f"frames per second: blank page {native:.1f}, capped {capped:.1f}, 3D view {in_view:.1f}")
    assert capped <= 10 * 1.3, capped  # ?fps= defaults to 10
    assert in_view <= 10 * 1.3, in_view
    if native > 20:  # the cap, not the machine, held it down
        assert capped < native / 2


def _view_pixels(page):
    import io

    from PIL import Image

    png = page.locator("#view").screenshot(timeout=120_000)
    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)


def test_the_3d_scene_follows_an_obstacle_moved_through_the_api(page, console):
    page.locator("#view").scroll_into_view_if_needed()
    # Pixels that changed clearly in 1 s: few once the scene has loaded and settled, when
    # nothing but the hand's tremor moves (a slow machine may still be streaming meshes).
    first = _view_pixels(page)
    for _ in range(20):
        page.wait_for_timeout(1000)
        latest = _view_pixels(page)
        idle = int((np.abs(latest - first) > 40).sum())
        first = latest
        if idle < 60:
            break
    _api(console, "PUT", "/obstacles/obstacle_2", {"x": 0.40, "y": 0.22, "radius": 0.04})
    for _ in range(15):  # a loaded machine's software WebGL may take seconds to redraw
        page.wait_for_timeout(1000)
        moved = int((np.abs(_view_pixels(page) - first) > 40).sum())
        if moved > 3 * idle + 50:
            break
    page.screenshot(path=str(OUT / "obstacle_moved.png"), timeout=SHOT_MS)
    print(f"clearly changed pixels: idle {idle}, after the move {moved}")
    assert moved > 3 * idle + 50  # the obstacle, its gizmo and its fixture shell moved


def test_the_view_is_framed_from_its_own_process_or_from_the_page_s_origin(page):
    """``haptwin.view-site`` = ``same`` frames the 3D view from the page's own origin
    (sharing its renderer), else from the partner loopback name, in its own process; the
    stream keeps arriving either way. (Frame and stream rates and a click's latency in
    the three states: ``python bench/browser_rates.py --json``.)"""
    page.wait_for_selector("#connection.ok")
    for site, origin in (("same", "http://127.0.0.1"), ("", "http://localhost")):
        page.evaluate(f"localStorage.setItem('haptwin.view-site', '{site}')")
        page.set_checked("#view_on", False)
        page.set_checked("#view_on", True)
        assert page.get_attribute("#view", "src").startswith(origin)
        before = page.evaluate("window.haptwinStats.messages")
        page.wait_for_function(f"window.haptwinStats.messages > {before}")
    page.evaluate("localStorage.removeItem('haptwin.view-site')")


def test_plots_update_with_axes_and_units(page):
    page.wait_for_timeout(1500)
    grab = "document.querySelector('#plot_error canvas').toDataURL()"
    first = page.evaluate(grab)
    page.wait_for_timeout(1500)
    assert page.evaluate(grab) != first
    assert page.locator("#plot_error .u-title").inner_text().startswith("Torque error")
    assert "N·m" in page.locator("#plot_master").inner_text()  # the y axis's unit
    assert "t [s]" in page.locator("#plot_master").inner_text()


def test_hide_3d_closes_the_view_and_shows_it_again(page, console):
    page.wait_for_selector("#connection.ok")
    page.set_checked("#view_on", True)
    assert _wait_for(lambda: _api(console, "GET", "/view")["clients"] >= 1, timeout=120)
    page.set_checked("#view_on", False)
    assert page.is_hidden("#view") and page.get_attribute("#view", "src") == "about:blank"
    assert "3D view switched off" in page.inner_text("#view_note")
    assert _wait_for(lambda: _api(console, "GET", "/view")["clients"] == 0)  # no websocket
    assert page.evaluate("document.documentElement.scrollWidth") <= SIZE["width"]
    page.screenshot(path=str(OUT / "view_off.png"), timeout=SHOT_MS)
    page.set_checked("#view_on", True)
    assert _wait_for(lambda: _api(console, "GET", "/view")["clients"] >= 1, timeout=120)
