"""Rules the code base keeps: lint clean, the real-time side free of web imports, the
packages layered with their dependencies one way, and no module importing in a circle."""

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


#: haptwin's packages, lowest first: each imports only those before it (and itself).
LAYERS = [
    "errors",
    "ranges",
    "serialize",
    "task",
    "control",
    "sim",
    "runtime",
    "study",
    "server",
    "cli",
]
PACKAGE = ROOT / "haptwin"


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _haptwin_imports() -> dict[str, set[str]]:
    """Every haptwin module and the haptwin modules it imports (anywhere in it, lazy
    imports too: a lazy import does not break a circle, it hides one)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        targets = set()
        for m in imported_modules(path):
            if m.startswith("haptwin."):
                # "from haptwin.x import y" may name a module y or a name in x
                while m not in modules and "." in m:
                    m = m.rsplit(".", 1)[0]
                targets.add(m)
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("haptwin"):
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    if sub in modules:
                        targets.add(sub)
        graph[name] = targets - {name}
    return graph


def _layer(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else ""
    return LAYERS.index(top) if top in LAYERS else -1


def test_every_package_imports_only_the_layers_below_it():
    graph = _haptwin_imports()
    unknown = sorted({m.split(".")[1] for m in graph if "." in m} - set(LAYERS) - {"web"})
    assert not unknown, f"packages missing from LAYERS: {unknown}"
    upward = sorted(
        f"{a} imports {b}" for a, bs in graph.items() for b in bs if _layer(b) > _layer(a)
    )
    assert not upward, "\n".join(upward)


def test_the_product_imports_no_test_code_and_asks_for_no_test_runner():
    """Test-only drivers (a scripted hand, lost commands) live in ``tests/helpers`` and
    reach an arm process only through a test's Python (``ArmProcessConfig.wrap``)."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if any(m == "tests" or m.startswith("tests.") for m in imported_modules(path)):
            found.append(f"{path.relative_to(ROOT)} imports tests")
        if "PYTEST_CURRENT_TEST" in path.read_text():
            found.append(f"{path.relative_to(ROOT)} looks for a test runner")
    assert not found, "\n".join(found)


def test_no_module_imports_in_a_circle():
    graph = _haptwin_imports()
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, "\n".join(cycles)


def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(pathlib.Path(sys.executable).with_name("ruff"))
    result = subprocess.run([ruff, "check", str(ROOT)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
