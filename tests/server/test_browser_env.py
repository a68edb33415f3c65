"""Without Chromium the browser tests skip and say how to get it; under
HAPTWIN_REQUIRE_BROWSER=1 they fail instead (runs everywhere: no browser needed)."""

import os
import stat

import pytest

from tests.server import browser_env


@pytest.fixture
def no_browsers(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # nothing named chromium on PATH
    monkeypatch.delenv("HAPTWIN_CHROMIUM", raising=False)
    monkeypatch.delenv("HAPTWIN_REQUIRE_BROWSER", raising=False)
    return tmp_path


def _executable(folder, name):
    path = folder / name
    path.write_text("#!/bin/sh\n")
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return str(path)


def test_without_a_browser_the_tests_skip_naming_apt_get(no_browsers):
    assert browser_env.chromium_path() is None
    with pytest.raises(pytest.skip.Exception) as skipped:
        browser_env.require_chromium()
    assert "no chromium on PATH" in str(skipped.value)
    assert "apt-get install chromium" in str(skipped.value)


def test_required_they_fail_instead(no_browsers, monkeypatch):
    monkeypatch.setenv("HAPTWIN_REQUIRE_BROWSER", "1")
    with pytest.raises(pytest.fail.Exception) as failed:
        browser_env.require_chromium()
    assert "HAPTWIN_REQUIRE_BROWSER=1 but no chromium on PATH" in str(failed.value)


def test_the_first_browser_on_path_in_order_or_the_named_one(no_browsers, monkeypatch):
    chrome = _executable(no_browsers, "google-chrome")
    assert browser_env.chromium_path() == chrome
    found = _executable(no_browsers, "chromium-browser")
    assert browser_env.chromium_path() == found  # chromium-browser before google-chrome
    named = _executable(no_browsers.parent, "my-chromium")
    monkeypatch.setenv("HAPTWIN_CHROMIUM", named)
    assert browser_env.chromium_path() == named
    monkeypatch.setenv("HAPTWIN_CHROMIUM", os.path.join(str(no_browsers), "absent"))
    assert browser_env.chromium_path() is None  # a named browser that is not there
    with pytest.raises(pytest.skip.Exception) as skipped:
        browser_env.require_chromium()
    assert "no browser at HAPTWIN_CHROMIUM=" in str(skipped.value)
