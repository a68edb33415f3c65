"""The study page in headless Chromium (as ``test_browser``): participant data that cannot
be mis-entered, the next trial named and confirmed, rows updated in place, a replay in
the page. Screenshots go to ``test-output/browser/``.

A console of its own, without a page on its 3D view: the study page does not show one,
and a software-rendered WebGL page would starve a 2-core machine.
"""

import time
import urllib.error
from urllib.parse import urlsplit

import pytest

from tests.server.test_browser import (  # noqa: F401 (fixtures)
    DOCS_IMG,
    OUT,
    SHOT_MS,
    TOKEN,
    _api,
    _start_console,
    browser,
    chromium,
    free_port,
)

pytestmark = pytest.mark.browser

SIZES = {"1440x900": {"width": 1440, "height": 900}, "1280x720": {"width": 1280, "height": 720}}


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("study-page-data")


@pytest.fixture(scope="module")
def console(data_dir, chromium):  # noqa: F811 (the fixture imported above)
    log = (data_dir / "haptwin-up.log").open("w")
    port = free_port()
    proc = _start_console(data_dir, port, free_port(), log)
    yield f"http://127.0.0.1:{port}"
    proc.terminate()
    proc.wait(120)  # the damped stop, on a loaded machine
    log.close()


@pytest.fixture
def study_page(console, browser):  # noqa: F811 (the fixture imported above)
    """``open(study_id, size)``: the study page with that study chosen, at ``size``."""
    contexts = []

    def open_page(study_id: int, size: str = "1440x900"):
        context = browser.new_context(viewport=SIZES[size])
        contexts.append(context)
        context.add_cookies([{"name": "haptwin_token", "value": TOKEN, "url": console}])
        page = context.new_page()
        page.set_default_timeout(120_000)  # generous: the machine is shared and loaded
        page.goto(f"{console}/study", wait_until="domcontentloaded")
        page.wait_for_selector(f"#study option[value='{study_id}']", state="attached")
        page.select_option("#study", str(study_id))
        page.wait_for_function(
            "document.getElementById('study_info').textContent.includes('participant')"
        )
        return page

    yield open_page
    for context in contexts:
        context.close()


def _study(console, name, per_condition=1):
    return _api(console, "POST", "/studies", {"name": name, "trials_per_condition": per_condition})


def _page_width(page) -> int:
    return page.evaluate("document.documentElement.scrollWidth")


def _shots(page, name) -> None:
    """Screenshots at both sizes; nothing may widen the page at either."""
    for size, viewport in SIZES.items():
        page.set_viewport_size(viewport)
        page.wait_for_timeout(300)
        assert _page_width(page) <= viewport["width"], (size, _page_width(page))
        page.screenshot(path=str(OUT / f"{name}_{size}.png"), full_page=True, timeout=SHOT_MS)
    # the docs' copy, at the larger size (``docs/running-a-study.md``)
    page.set_viewport_size(SIZES["1440x900"])
    page.wait_for_timeout(300)
    page.screenshot(path=str(DOCS_IMG / f"{name.replace('_', '-')}.png"), timeout=SHOT_MS)


def test_participant_fields_cleared_after_a_save_and_not_given_is_explicit(console, study_page):
    study = _study(console, "entry")
    page = study_page(study["id"])
    page.fill("#p_code", "P01")
    page.fill("#p_age", "29")
    page.fill("#p_gender", "female")
    page.select_option("#p_hand", "right")
    page.click("#p_add")
    page.wait_for_selector("#participants tbody tr[data-code='P01']")
    # Every field is cleared, and what was saved is confirmed from the server's answer.
    assert [page.input_value(f) for f in ("#p_code", "#p_age", "#p_gender", "#p_hand")] == [
        "",
        "",
        "",
        "",
    ]
    assert not page.is_checked("#p_age_none") and not page.is_checked("#p_gender_none")
    saved = page.inner_text("#p_saved")
    assert "P01" in saved and "age 29" in saved and "handedness right" in saved
    # P02 with its code only: refused, each unanswered field named and marked, nothing saved.
    page.fill("#p_code", "P02")
    page.click("#p_add")
    refusal = page.locator("#messages .msg.error", has_text="Add participant not saved")
    refusal.wait_for()
    assert "age, gender, handedness unanswered" in refusal.inner_text()
    for field in ("#p_age", "#p_gender", "#p_hand"):
        assert page.get_attribute(field, "aria-invalid") == "true"
    codes = [p["code"] for p in _api(console, "GET", f"/studies/{study['id']}/participants")]
    assert codes == ["P01"]
    assert page.input_value("#p_code") == "P02"  # kept, to be completed
    # "not given", chosen for each: saved as nothing, shown as "not given".
    page.check("#p_age_none")
    page.check("#p_gender_none")
    page.select_option("#p_hand", "not given")
    page.click("#p_add")
    row = page.locator("#participants tbody tr[data-code='P02']")
    row.wait_for()
    cells = row.locator("td").all_inner_texts()
    assert cells[1:4] == ["not given", "not given", "not given"]
    assert page.locator("#participants tbody tr[data-code='P01'] td").all_inner_texts()[1:4] == [
        "29",
        "female",
        "right",
    ]
    people = {p["code"]: p for p in _api(console, "GET", f"/studies/{study['id']}/participants")}
    assert (people["P02"]["age"], people["P02"]["gender"], people["P02"]["handedness"]) == (
        None,
        None,
        None,
    )
    assert (people["P01"]["age"], people["P01"]["handedness"]) == (29, "right")
    assert "age not given" in page.inner_text("#p_saved")
    # The refusal went once the same action succeeded.
    assert refusal.count() == 0
    assert page.input_value("#p_code") == "" and not page.is_checked("#p_age_none")
    assert page.input_value("#p_hand") == ""
    _shots(page, "study_participants")


def test_focus_survives_updates_and_the_next_trial_is_named_and_confirmed(console, study_page):
    study = _study(console, "focus", per_condition=2)
    person = _api(console, "POST", f"/studies/{study['id']}/participants", {"code": "F01"})
    first = person["condition_order"][0]
    page = study_page(study["id"])
    run = page.locator("#participants tbody tr[data-code='F01'] button.next")
    run.wait_for()
    assert run.inner_text() == f"run #1 · {first}"
    # Its row in the trials table is marked as the next.
    (marked,) = page.locator("#trials tbody tr.next").all()
    cells = marked.locator("td").all_inner_texts()
    assert (cells[2], cells[3], cells[4], cells[7]) == ("F01", "1", first, "pending")
    polls = []
    page.on("request", lambda r: polls.append(r.url) if r.url.endswith("/trials") else None)
    run.focus()
    page.evaluate(
        "window.held = document.activeElement;"
        "window.heldRow = document.querySelector('#trials tbody tr.next')"
    )
    page.wait_for_timeout(5000)
    assert len(polls) >= 2  # the tables were refreshed meanwhile
    assert page.evaluate("document.activeElement === window.held && window.held.isConnected")
    assert page.evaluate("window.heldRow.isConnected && window.heldRow.classList.contains('next')")
    # Enter on the focused button asks first; cancel starts nothing and gives focus back.
    page.keyboard.press("Enter")
    page.wait_for_selector("#confirm_run:not([hidden])")
    text = page.inner_text("#confirm_text")
    assert f"F01's trial #1 · {first}" in text and "repetition 1, attempt 1" in text
    assert page.evaluate("document.activeElement.id") == "confirm_yes"
    page.click("#confirm_no")
    assert page.is_hidden("#confirm_run")
    assert page.evaluate("document.activeElement === window.held")
    page.wait_for_timeout(2500)
    trials = _api(console, "GET", f"/studies/{study['id']}/trials")
    assert {t["status"] for t in trials} == {"pending"}
    _shots(page, "study_next_trial")


def _clear_stop(console) -> None:
    """Reset until no stop is latched and both arms are coupled: a reset clears the
    latch at once, and an align that then fails (a loaded machine) latches ``startup``
    again, so the faults alone say too early."""
    for _ in range(6):
        try:
            _api(console, "POST", "/reset")
        except urllib.error.HTTPError as exc:  # a command unanswered on a loaded machine
            if exc.code != 503:
                raise
            print(f"reset: {exc.read().decode()}")
            time.sleep(3)
            continue
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            state = _api(console, "GET", "/state")
            if state["faults"]["master"] or state["faults"]["slave"]:
                break  # latched again: reset again
            if set(state["phase"].values()) == {"coupled"}:
                return
            time.sleep(0.5)
    raise AssertionError(f"the arms do not couple: {_api(console, 'GET', '/state')['faults']}")


NEXT_R01 = "#participants tbody tr[data-code='R01'] button.next"


def test_replay_in_page_opens_a_finished_trial_in_the_viewer(console, study_page):
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    study = _study(console, "replay")
    person = _api(console, "POST", f"/studies/{study['id']}/participants", {"code": "R01"})
    page = study_page(study["id"])
    origin = urlsplit(console).netloc
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    # Run the next trial from the page (confirmed), with the simulated operator, once the
    # page sees the arms clear (a loaded machine can latch a stop again meanwhile).
    page.check("#autopilot")
    run = page.locator(NEXT_R01)
    for attempt in range(4):
        _clear_stop(console)
        try:
            page.wait_for_function(
                "(s) => !document.querySelector(s).disabled", arg=NEXT_R01, timeout=20_000
            )
            break
        except PlaywrightTimeout:
            print(f"attempt {attempt}: {page.inner_text('#live')}")
    run.click()
    page.click("#confirm_yes")
    trial = None
    deadline = time.monotonic() + 120
    while trial is None or trial["status"] == "pending":
        assert time.monotonic() < deadline, "the trial did not start"
        time.sleep(0.5)
        trial = _api(console, "GET", f"/studies/{study['id']}/trials")[0]
    row = page.locator(f"#trials tbody tr[data-key='{trial['id']}']")
    row.locator("button.abort:visible").wait_for(timeout=90_000)
    page.wait_for_timeout(3000)  # a few seconds of it recorded
    row.locator("button.abort").click()
    row.locator("td.status-aborted").wait_for(timeout=120_000)
    assert row.locator("button.abort").is_hidden()  # a finished row has none
    replay = row.locator("button.replay")
    replay.wait_for(state="visible", timeout=180_000)  # once its .rrd is written
    assert person["id"] == trial["participant_id"]
    assert row.locator("code.cmd").inner_text().startswith("rerun ")
    replay.click()
    page.wait_for_selector("#replay_panel:not([hidden])")
    deadline = time.monotonic() + 60
    while not (frames := [f for f in page.frames if "/replay/viewer/" in f.url]):
        assert time.monotonic() < deadline, "the viewer's frame never loaded"
        page.wait_for_timeout(300)
    frame = frames[0]
    frame.wait_for_selector("#the_canvas_id", state="attached")
    # The viewer's application starts (49 MB of WebAssembly, compiled on a loaded machine)
    # and fetches the trial's recording from the console, with the page's cookie. The
    # predicates are functions, not strings: the viewer's policy forbids eval.
    frame.wait_for_function("() => window._handle !== undefined", timeout=300_000)
    rrd = f"/replay/study-trials/{trial['id']}/replay.rrd"
    deadline = time.monotonic() + 60
    while not any(urlsplit(u).path == rrd for u in requests):
        assert time.monotonic() < deadline, f"the viewer never asked for {rrd}: {requests}"
        page.wait_for_timeout(300)
    page.wait_for_timeout(3000)
    assert not frame.evaluate("() => window._handle.has_panicked()")
    outside = [
        u
        for u in requests
        if urlsplit(u).scheme in ("http", "https", "ws", "wss") and urlsplit(u).netloc != origin
    ]
    assert outside == []  # nothing from the internet
    page.set_viewport_size(SIZES["1280x720"])
    page.wait_for_timeout(500)
    assert _page_width(page) <= SIZES["1280x720"]["width"]  # the long rerun path included
    # The viewer renders without pause in software WebGL: on a loaded machine a frame for
    # the screenshot may not come in time, and then the picture is left out.
    for size in ("1280x720", "1440x900"):
        page.set_viewport_size(SIZES[size])
        try:
            page.screenshot(path=str(OUT / f"study_replay_{size}.png"), timeout=SHOT_MS)
            if size == "1440x900":
                page.screenshot(path=str(DOCS_IMG / "study-replay.png"), timeout=SHOT_MS)
        except PlaywrightTimeout:
            print(f"no screenshot of the replay at {size}: no frame in time")
