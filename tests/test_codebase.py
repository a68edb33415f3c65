"""Rules the code base keeps: lint clean, and the real-time side free of web imports."""

import ast
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
REAL_TIME = [ROOT / "haptwin" / "control", ROOT / "haptwin" / "sim"]
FORBIDDEN = {"fastapi", "viser", "uvicorn", "starlette", "rerun", "pyarrow", "haptwin.server"}


def imported_modules(path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize(
    "path", [p for d in REAL_TIME for p in sorted(d.rglob("*.py"))], ids=lambda p: p.name
)
def test_real_time_side_never_imports_the_web(path):
    bad = {
        m for m in imported_modules(path) if any(m == f or m.startswith(f + ".") for f in FORBIDDEN)
    }
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(pathlib.Path(sys.executable).with_name("ruff"))
    result = subprocess.run([ruff, "check", str(ROOT)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
