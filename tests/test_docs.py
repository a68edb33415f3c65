"""The README stays short, every page the docs' nav names exists, and the generated
reference pages say what the code says."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README_MAX_LINES = 150


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _nav_pages() -> list[str]:
    """Every ``*.md`` the nav of mkdocs.yml names (read as text: the file uses no tags)."""
    text = (ROOT / "mkdocs.yml").read_text()
    nav = text[text.index("\nnav:") :]
    return re.findall(r":\s*([\w./-]+\.md)\s*$", nav, flags=re.MULTILINE)


def test_readme_is_at_most_150_lines():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def test_readme_links_into_docs_exist():
    text = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\((docs/[^)#]+)", text)
    assert links, "the README links into the docs"
    generated = set(_hooks().GENERATED)
    missing = [
        link for link in links if not (ROOT / link).exists() and Path(link).name not in generated
    ]
    assert not missing, f"README links to missing docs: {missing}"


def test_every_nav_page_exists_or_is_generated():
    pages = _nav_pages()
    for name in (
        "console-tour.md",
        "running-a-study.md",
        "lab-setup.md",
        "lab-safety.md",
        "link-security.md",
        "study-records.md",
        "stream-and-estop.md",
        "input-validation.md",
        "configuration.md",
        "rest-api.md",
    ):
        assert name in pages, f"mkdocs.yml's nav does not name {name}"
    generated = set(_hooks().GENERATED)
    missing = [p for p in pages if p not in generated and not (DOCS / p).is_file()]
    assert not missing, f"mkdocs.yml's nav names pages that are not in docs/: {missing}"


def test_configuration_page_states_the_ranges_of_the_code():
    from haptwin.control.config import FIXTURE_GAIN_N
    from haptwin.control.robot_bounds import WATCHDOG_MAX_S

    page = _hooks().configuration_page()
    assert f"| `coupling.fixture.gain` | {FIXTURE_GAIN_N} |" in page
    assert f"| `limits.watchdog_s` | (0, {WATCHDOG_MAX_S:g}] s |" in page
    assert "| `seed` | [0, 4294967295] |" in page
    assert "| `FIXTURE_GAIN_N` | `haptwin.control.config` | [0, 20] N |" in page


def test_configuration_page_lists_every_table_of_the_file():
    from haptwin.runtime import config_file

    page = _hooks().configuration_page()
    for key in config_file._TOP:
        assert f"`{key}`" in page


def test_rest_api_page_lists_the_apps_routes():
    hooks = _hooks()
    spec = hooks.openapi()
    page = hooks.rest_api_page()
    assert spec["paths"], "the app has routes"
    for path, item in spec["paths"].items():
        for method in item:
            assert f"## {method.upper()} `{path}`" in page
    assert "## PUT `/api/link`" in page
