"""The console page's frame rate, the stream rate it receives and a click's latency, in
headless Chromium, with the 3D view in its own process (framed from the partner
loopback name ``localhost``), the same view framed from the page's own origin (sharing
its renderer), and off: the three one after the other on the same machine state.

It starts ``haptwin up`` on the built-in simulation and drives the page with
Playwright and a Chromium (``$HAPTWIN_CHROMIUM``, else ``chromium`` on PATH), with the
browser tests' flags (software WebGL). The figures are the page's own counters
(``window.haptwinStats``: animation frames and stream messages) over ``--seconds``,
after the view has had ``--settle`` seconds to load its scene.

Usage: ``python bench/browser_rates.py [--seconds 5] [--settle 8] --json``
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOKEN = "browser-rates-token"
#: The browser tests' Chromium flags (``tests/server/test_browser.py``).
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]
STATES = ("off", "own_process", "same_origin")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _up(data: pathlib.Path, port: int, log) -> subprocess.Popen:
    """``haptwin up`` on ``port``, once it answers."""
    command = [sys.executable, "-m", "haptwin.cli.main", "up", "--port", str(port)]
    command += ["--view-port", str(_free_port()), "--token", TOKEN, "--overrun", "report"]
    command += ["--data", str(data)]
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    deadline = time.monotonic() + 300
    while True:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5)
        except urllib.error.HTTPError:
            return proc  # 401 without the token: the server is up
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise SystemExit(f"haptwin up did not start: see {log.name}") from None
            time.sleep(0.3)


def _rates(page, seconds: float) -> tuple[float, float]:
    """The page's animation frames and stream messages per second over ``seconds``."""
    before = page.evaluate("({...window.haptwinStats, now: performance.now()})")
    page.wait_for_timeout(int(seconds * 1000))
    after = page.evaluate("({...window.haptwinStats, now: performance.now()})")
    span = (after["now"] - before["now"]) / 1000
    return (
        (after["frames"] - before["frames"]) / span,
        (after["messages"] - before["messages"]) / span,
    )


def _click_latency_ms(page, timeout_ms: float = 120_000) -> float | None:
    """From a click on a condition button to the stream showing it active [ms]; ``None``
    if the page did not take the click within ``timeout_ms``."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    now = page.evaluate("document.querySelector('#condition button.active').dataset.c")
    other = "position" if now != "position" else "torque"
    start = time.monotonic()
    try:
        page.click(f"#condition button[data-c='{other}']", timeout=timeout_ms)
        page.wait_for_selector(f"#condition button.active[data-c='{other}']", timeout=timeout_ms)
    except PlaywrightTimeout:
        return None
    return round(1000 * (time.monotonic() - start))


def measure(page, seconds: float, settle: float) -> dict[str, dict]:
    """Each of ``STATES``: frames per second, stream messages per second, click latency."""
    page.wait_for_selector("#connection.ok")
    out = {}
    for state in STATES:
        site = "same" if state == "same_origin" else ""
        page.evaluate(f"localStorage.setItem('haptwin.view-site', '{site}')")
        page.set_checked("#view_on", False)
        if state != "off":
            page.set_checked("#view_on", True)
        page.wait_for_timeout(int(1000 * (min(settle, 2.0) if state == "off" else settle)))
        fps, hz = _rates(page, seconds)
        out[state] = {
            "frames_per_s": round(fps, 1),
            "stream_per_s": round(hz, 1),
            "click_to_shown_ms": _click_latency_ms(page),
        }
    page.evaluate("localStorage.removeItem('haptwin.view-site')")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="each state's window [s]")
    parser.add_argument("--settle", type=float, default=8.0, help="the view's load time [s]")
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args()
    chromium = os.environ.get("HAPTWIN_CHROMIUM") or shutil.which("chromium")
    if not chromium:
        raise SystemExit("no chromium: apt-get install chromium, or set HAPTWIN_CHROMIUM")
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as data, open(pathlib.Path(data) / "up.log", "w") as log:
        port = _free_port()
        proc = _up(pathlib.Path(data), port, log)
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium, args=ARGS)
                page = browser.new_page(viewport={"width": 1600, "height": 1000})
                page.set_default_timeout(180_000)
                page.goto(f"http://127.0.0.1:{port}/?token={TOKEN}", wait_until="domcontentloaded")
                out = measure(page, args.seconds, args.settle)
                browser.close()
        finally:
            proc.terminate()
            proc.wait(30)
    out["date"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    if args.json:
        print(json.dumps(out))
    else:
        for state in STATES:
            print(state, json.dumps(out[state]))


if __name__ == "__main__":
    main()
