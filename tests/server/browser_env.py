"""Which Chromium the browser tests drive, and what they do without one.

The browser is ``$HAPTWIN_CHROMIUM``, else ``chromium``, ``chromium-browser`` or
``google-chrome`` on PATH. Without one the tests skip and name ``apt-get install
chromium``; with ``HAPTWIN_REQUIRE_BROWSER=1`` (as ``.ci/run`` sets) they fail instead.
"""

import os
import shutil

import pytest

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def chromium_path() -> str | None:
    """The browser to drive: ``$HAPTWIN_CHROMIUM`` or the first of BROWSERS on PATH."""
    named = os.environ.get("HAPTWIN_CHROMIUM")
    if named:
        return shutil.which(named) or (named if os.path.exists(named) else None)
    return next((found for name in BROWSERS if (found := shutil.which(name))), None)


def missing(why: str) -> None:
    """Skip (or fail, under ``HAPTWIN_REQUIRE_BROWSER=1``) saying ``why`` and the fix."""
    message = f"{why}; to run the browser tests: apt-get install chromium"
    if os.environ.get("HAPTWIN_REQUIRE_BROWSER") == "1":
        pytest.fail(f"HAPTWIN_REQUIRE_BROWSER=1 but {message}", pytrace=False)
    pytest.skip(message)


def require_chromium() -> str:
    """The path of a Chromium to drive and Playwright, or ``missing``."""
    path = chromium_path()
    if path is None:
        named = os.environ.get("HAPTWIN_CHROMIUM")
        missing(f"no browser at HAPTWIN_CHROMIUM={named}" if named else "no chromium on PATH")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing("playwright is not installed")
    return path
