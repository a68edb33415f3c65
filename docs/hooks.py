"""mkdocs hooks: the pages that are generated from the code, never written by hand.

- ``configuration.md``: every key of the configuration file with its range, read from
  ``haptwin/runtime/config_file.py`` (the checks it runs on each key) and the ``Range``
  constants of ``haptwin/ranges.py``'s users, plus the defaults of the tables built
  straight from a config dataclass.
- the package tree on ``architecture.md`` (``<!-- package-tree -->``), from the source.
- ``rest-api.md``: every route of the console from ``create_app(...).openapi()``, with its
  methods, summary and status codes.

``GENERATED`` maps each page to the function that writes it, so the tests can render
them without a build.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "haptwin"

#: Functions of config_file.py whose key prefix is not a literal ``where = "..."``.
_WHERE = {"_joint_gains": "coupling.{slave,position}", "_obstacles": "obstacles[i]"}
#: Loop variables in a key's f-string, as the keys they stand for.
_NAMES = {"k": "{real,virtual}"}
#: The checks in ``runtime.config_values`` that take a key and a range or bounds.
_RANGE_CHECKS = {"within", "numbers_within"}
_BOUND_CHECKS = {"number", "numbers", "integer"}


def _text(node: ast.expr, where: str) -> str | None:
    """A key argument as text: a literal, or an f-string with ``{where}`` filled in."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        parts = []
        for value in node.values:
            if isinstance(value, ast.Constant):
                parts.append(str(value.value))
            elif isinstance(value, ast.FormattedValue) and isinstance(value.value, ast.Name):
                name = value.value.id
                parts.append(where if name == "where" else _NAMES.get(name, f"{{{name}}}"))
            else:
                parts.append("…")
        return "".join(parts)
    return None


def _where(function: ast.FunctionDef) -> str:
    for node in ast.walk(function):
        if (
            isinstance(node, ast.Assign)
            and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
            and node.targets[0].id == "where"
            and isinstance(node.value, ast.Constant)
        ):
            return str(node.value.value)
    return _WHERE.get(function.name, "…")


def _bounds(low: object, high: object, low_open: bool, unit: str) -> str:
    """Bounds as a range's text; per-joint bounds (tuples) joined by ``/``."""

    def join(x: object) -> str:
        if isinstance(x, tuple):
            return "/".join(join(b) for b in x)
        return str(x) if isinstance(x, int) else f"{x:g}"

    suffix = f" {unit}" if unit else ""
    return f"{'(' if low_open else '['}{join(low)}, {join(high)}]{suffix}"


def config_keys() -> list[tuple[str, str]]:
    """(key, allowed range) for every bounded key ``config_file.py`` checks, in file order."""
    from haptwin.runtime import config_file

    namespace = vars(config_file)
    tree = ast.parse(inspect.getsource(config_file))
    rows: list[tuple[str, str]] = []
    for function in tree.body:
        if not isinstance(function, ast.FunctionDef):
            continue
        where = _where(function)
        scope = _local_names(function, namespace)
        for node in ast.walk(function):
            if not (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and isinstance(node.func.value, ast.Name)
                and node.func.value.id == "v"
            ):
                continue
            name = node.func.attr
            key = _text(node.args[0], where) if node.args else None
            if key is None:
                continue
            if name in _RANGE_CHECKS:
                bounds = eval(ast.unparse(node.args[-1]), scope)  # noqa: S307 (our source)
            elif name in _BOUND_CHECKS:
                low, high = (eval(ast.unparse(a), scope) for a in node.args[-2:])  # noqa: S307
                kw = {k.arg: eval(ast.unparse(k.value), scope) for k in node.keywords}  # noqa: S307
                bounds = _bounds(low, high, kw.get("low_open", False), kw.get("unit", ""))
            else:
                continue
            size = ""
            if name in {"numbers_within", "numbers"} and len(node.args) >= 3:
                arg = node.args[2]
                size = f" ×{arg.value}" if isinstance(arg, ast.Constant) else ""
            rows.append((key, f"{bounds}{size}"))
    return rows


def _local_names(function: ast.FunctionDef, namespace: dict) -> dict:
    """``namespace`` plus the function's own plain assignments of values it can compute
    from it (``reach = KEEP_OUT_REACH_M``), for the bounds that name them."""
    scope = dict(namespace)
    for node in ast.walk(function):
        if isinstance(node, ast.Assign) and [type(t) for t in node.targets] == [ast.Name]:
            try:
                scope[node.targets[0].id] = eval(ast.unparse(node.value), scope)  # noqa: S307
            except Exception:  # noqa: BLE001 (a value of the call's arguments: not a bound)
                continue
    return scope


def range_constants() -> list[tuple[str, str, str]]:
    """(module, name, range) of every module-level ``NAME = Range(...)`` in the package."""
    from haptwin.ranges import Range

    rows = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        names = [
            node.targets[0].id
            for node in tree.body
            if isinstance(node, ast.Assign)
            and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
            and isinstance(node.value, ast.Call)
            and getattr(node.value.func, "id", None) == "Range"
        ]
        if not names:
            continue
        module_name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        module = importlib.import_module(module_name)
        for name in names:
            value = getattr(module, name)
            assert isinstance(value, Range), f"{module_name}.{name}"
            rows.append((module_name, name, str(value)))
    return rows


def _defaults() -> dict[str, object]:
    """The tables built straight from a config dataclass, each with its default."""
    from haptwin.control.config import CouplingConfig
    from haptwin.control.lab_config import CollisionConfig, NetLinkConfig, StartupConfig
    from haptwin.task.layout import TaskLayout

    return {
        "layout": TaskLayout(),
        "coupling.master_cap": CouplingConfig().master_cap,
        "collision": CollisionConfig(),
        "startup": StartupConfig(),
        "link": NetLinkConfig(),
    }


def _cell(value: object) -> str:
    if dataclasses.is_dataclass(value):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    text = repr(value).replace("|", "\\|")
    return f"`{text}`" if len(text) < 120 else f"`{text[:117]}…`"


def configuration_page() -> str:
    """The configuration reference, Markdown."""
    from haptwin.runtime import config_file as cf

    out = [
        "# Configuration reference",
        "",
        "*Generated at build time from `haptwin/runtime/config_file.py` and the `Range`",
        "constants (`haptwin/ranges.py`); edit those, not this page.*",
        "",
        "`haptwin up`, `haptwin trial`, `haptwin study` and `haptwin doctor` take the same",
        "`--config FILE` (TOML), read whole into one `Settings` before anything starts: a",
        "missing file, an unknown key, a value of the wrong type or one outside its range",
        "exits with status 2 and a message naming the key and what is allowed. The API's",
        "request schemas use the same ranges, so the console refuses what the file refuses.",
        "",
        "## The file, by example",
        "",
        "From the module's own description:",
        "",
    ]
    doc = inspect.getdoc(cf) or ""
    for block in doc.split("::\n")[1:]:
        lines = block.split("\n\n")
        code = []
        for paragraph in lines:
            if code and not paragraph.startswith("    "):
                break
            code.append(paragraph)
        text = "\n\n".join(code)
        out += ["```toml", "\n".join(line[4:] for line in text.splitlines()), "```", ""]
    out += [
        "## Tables and keys",
        "",
        "| where | keys |",
        "|---|---|",
        f"| top level | {', '.join(f'`{k}`' for k in sorted(cf._TOP))} |",
        f"| `[coupling]` | {', '.join(f'`{k}`' for k in sorted(cf._COUPLING))} |",
        f"| `[limits]` | {', '.join(f'`{k}`' for k in sorted(cf._LIMITS))} |",
        f"| `[[obstacles]]` | {', '.join(f'`{k}`' for k in sorted(cf._OBSTACLE))} |",
        f"| lab only | {', '.join(f'`[{k}]`' for k in sorted(cf._LAB))} |",
        "",
        "A lab needs both `[master]` and `[slave]` (`robot` = `fr3` | `panda`, `address`);",
        '`overrun = "report"` is refused with real arms (their driver watches their loop).',
        "",
        "## Bounded keys",
        "",
        "Every key the file reader checks against a range, as it checks it (`(` open,",
        "`[` closed; `×7` one value per joint).",
        "",
        "| key | allowed |",
        "|---|---|",
    ]
    out += [f"| `{key}` | {allowed} |" for key, allowed in config_keys()]
    out += [
        "",
        "## Tables from a config type",
        "",
        "These tables set the fields of a configuration type directly; each value must have",
        "the type and length of its default, and the type's own checks apply.",
        "",
    ]
    for table, default in _defaults().items():
        cls = type(default)
        out += [
            f"### `[{table}]`: `{cls.__module__}.{cls.__qualname__}`",
            "",
            (inspect.getdoc(cls) or "").split("\n\n")[0],
            "",
            "| key | default |",
            "|---|---|",
        ]
        out += [
            f"| `{f.name}` | {_cell(getattr(default, f.name))} |" for f in dataclasses.fields(cls)
        ]
        out.append("")
    out += [
        "## Every range",
        "",
        "Each range is stated once, next to the configuration type that holds its value;",
        "the file reader, the types and the API's schemas all use it.",
        "",
        "| constant | module | range |",
        "|---|---|---|",
    ]
    out += [f"| `{name}` | `{module}` | {text} |" for module, name, text in range_constants()]
    out += ["", "## `Settings`", "", "::: haptwin.runtime.config_file.Settings", ""]
    return "\n".join(out)


def openapi() -> dict:
    """The console's OpenAPI description, from an app around a supervisor whose control
    process is not started (its telemetry ring only: routes are not called)."""
    from haptwin.control.ipc.ring import TelemetryRing
    from haptwin.runtime.process import ProcessConfig
    from haptwin.runtime.supervisor import ControlSupervisor
    from haptwin.server.app import create_app

    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.ring = TelemetryRing.create()
    try:
        return create_app(supervisor, "docs").openapi()
    finally:
        supervisor.ring.close()


def rest_api_page() -> str:
    """The REST API reference, Markdown."""
    spec = openapi()
    out = [
        "# REST API",
        "",
        "*Generated at build time from the console's OpenAPI description",
        "(`create_app(...).openapi()`); a running console serves it at `/docs`.*",
        "",
        "Every `/api` route wants the token, as `Authorization: Bearer <token>` or the",
        "console's cookie (a cookie-authenticated write also needs",
        "`X-Haptwin-Client: console` and the console's own `Origin`). A missing or wrong",
        "token is a 401 before the body is read; a body over 1 MiB is a 413. `/api/stream`",
        "is a websocket (30 Hz telemetry), not listed by OpenAPI.",
        "",
        "| method | path | summary |",
        "|---|---|---|",
    ]
    routes = []
    for path, item in spec["paths"].items():
        for method, op in item.items():
            routes.append((path, method.upper(), op))
    out += [f"| {m} | `{p}` | {op.get('summary', '')} |" for p, m, op in routes]
    out.append("")
    for path, method, op in routes:
        out += [f"## {method} `{path}`", "", f"**{op.get('summary', '')}**", ""]
        description = (op.get("description") or "").strip()
        if description:
            out += [description, ""]
        body = op.get("requestBody", {}).get("content", {}).get("application/json", {})
        ref = body.get("schema", {}).get("$ref")
        if ref:
            out += [f"Request body: `{ref.rsplit('/', 1)[-1]}`.", ""]
        out += ["| status | meaning |", "|---|---|"]
        for status, response in op.get("responses", {}).items():
            out.append(f"| {status} | {response.get('description', '')} |")
        out.append("")
    return "\n".join(out)


def package_tree() -> str:
    """The ``haptwin`` package's folders and modules, each with its docstring's first line."""
    lines = ["| module | what it is |", "|---|---|"]
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(ROOT).as_posix()
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        first = doc.strip().split("\n\n")[0].replace("\n", " ").replace("|", "\\|")
        if len(first) > 160:
            first = first[:157] + "…"
        lines.append(f"| `{relative}` | {first} |")
    return "\n".join(lines)


#: Markers in a hand-written page and what replaces them at build time.
MARKERS: dict[str, Callable[[], str]] = {"<!-- package-tree -->": package_tree}

#: Each generated page and what writes it.
GENERATED: dict[str, Callable[[], str]] = {
    "configuration.md": configuration_page,
    "rest-api.md": rest_api_page,
}


def on_files(files, config):  # noqa: ANN001, ANN201 (mkdocs hook signature)
    """Add the generated pages to the site."""
    from mkdocs.structure.files import File

    for name, render in GENERATED.items():
        files.append(File.generated(config, name, content=render()))
    return files


def on_page_markdown(markdown, page, config, files):  # noqa: ANN001, ANN201 (mkdocs hook)
    """Fill in the generated parts of hand-written pages."""
    for marker, render in MARKERS.items():
        if marker in markdown:
            markdown = markdown.replace(marker, render())
    return markdown
