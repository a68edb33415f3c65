"""The 3D view after a console restart, in headless Chromium (as ``test_browser``).

In a module of its own: with the other browser tests' console and 3D page still open, two
consoles and two software-rendered WebGL pages starve a 2-core machine, and the page's
own scripts stall for minutes.
"""

import time

import pytest

from tests.server.test_browser import (  # noqa: F401 (fixtures)
    OUT,
    SHOT_MS,
    SIZE,
    TOKEN,
    _start_console,
    browser,
    chromium,
    free_port,
)

pytestmark = pytest.mark.browser


def test_the_3d_view_comes_back_after_a_console_restart_without_a_page_reload(
    browser,  # noqa: F811 (the fixture imported above)
    tmp_path,
):
    """A console restarted with the same token: viser's client does not reconnect by
    itself (viser 1.1.1 tries once), so the page loads the 3D view's frame again, and
    only the frame: the page itself keeps its state."""
    log = (tmp_path / "haptwin-up.log").open("w")
    port, view_port = free_port(), free_port()
    proc = _start_console(tmp_path / "data", port, view_port, log)
    page = browser.new_page(viewport=SIZE)
    page.set_default_timeout(240_000)  # software WebGL on a loaded machine: slow input
    try:
        page.goto(f"http://127.0.0.1:{port}/?token={TOKEN}", wait_until="domcontentloaded")
        page.wait_for_selector("#connection.ok")
        deadline = time.monotonic() + 120
        while not (frames := [f for f in page.frames if "/view/" in f.url]):
            assert time.monotonic() < deadline, "the 3D view's frame never appeared"
            page.wait_for_timeout(500)
        frame = frames[0]
        frame.wait_for_function("window.haptwinView && window.haptwinView.opens === 1")
        loaded = frame.evaluate("window.haptwinView.loadedAt")
        page.evaluate("window.haptwinMarker = 42")
        proc.terminate()
        proc.wait(30)
        frame.wait_for_function("window.haptwinView.closes >= 1 && !window.haptwinView.open")
        page.wait_for_selector("#connection.bad")
        proc = _start_console(tmp_path / "data", port, view_port, log)
        again = f"(v => v && v.open && v.loadedAt > {loaded})(window.haptwinView)"
        frame.wait_for_function(again)
        assert page.evaluate("window.haptwinMarker") == 42  # the same page
        page.wait_for_selector("#connection.ok")
        page.frame_locator("#view").locator("canvas").first.wait_for(state="visible")
        page.wait_for_timeout(3000)
        page.screenshot(path=str(OUT / "view_reconnected.png"), timeout=SHOT_MS)
    finally:
        page.close()
        proc.terminate()
        proc.wait(30)
        log.close()
