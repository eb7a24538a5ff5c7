"""The layout's rules, read from the sources: each layer imports only those below it, and no import runs in a circle.

The layers, bottom first (:data:`LAYERS`)::

    base (cavex: errors, ids, defaults, text files)  <  planner  <  executive  <  sim  <  sim.experiments
        <  monitor  <  cavex.cli

Within the executive, ``executive.comm < executive.workflow < executive.robot``. The ROS 2 interface
definitions (``rosdefs``, data) sit with the base; the ``ros2`` body (``rosbody``) is a part of the robot,
in the layer of ``executive.robot``. Every import counts:
at the top of a module, inside a function (a lazy import) and under ``TYPE_CHECKING`` alike, because
each is a dependency a reader has to follow.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("cavex", "bpmn", "rosdefs", "planner", "executive", "rosbody", "sim", "monitor")
"""The distribution's top-level packages (``pyproject.toml``)."""

LAYERS: tuple[tuple[str, ...], ...] = (
    ("cavex", "bpmn", "rosdefs"),
    ("planner",),
    ("executive", "executive.comm"),
    ("executive.workflow",),
    ("executive.robot", "rosbody"),
    ("sim",),
    ("sim.experiments",),
    ("monitor",),
    ("cavex.cli", "cavex.__main__"),
)
"""Bottom first: a module's layer is the one naming its longest package prefix; it may import from its own layer
and those before it."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> dict[str, Path]:
    return {_module_name(p): p for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))}


MODULES = _sources()


def _imports(path: Path) -> Iterator[tuple[int, str, list[str]]]:
    """(line, module, names) of every absolute import in the file, lazy and type-only ones included."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, []


def _targets(module: str, names: list[str]) -> list[str]:
    """The project's modules an import statement loads: ``from p import m`` names module ``p.m`` when there is one."""
    if module.split(".", maxsplit=1)[0] not in PACKAGES:
        return []
    subs = [f"{module}.{n}" for n in names if f"{module}.{n}" in MODULES]
    return subs if subs and len(subs) == len(names) else [module, *subs]


def graph() -> dict[str, dict[str, int]]:
    """Module -> {imported module: line of the first such import} over the whole distribution."""
    edges: dict[str, dict[str, int]] = {}
    for name, path in MODULES.items():
        out = edges.setdefault(name, {})
        for line, module, names in _imports(path):
            for target in _targets(module, names):
                if target != name:
                    out.setdefault(target, line)
    return edges


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of the longest package prefix of ``module``."""
    best, length = -1, -1
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > length:
                best, length = i, len(prefix)
    assert best >= 0, f"{module} is in no layer of LAYERS"
    return best


def cycles(edges: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def against_the_order(edges: dict[str, dict[str, int]]) -> list[str]:
    """Every import from a higher layer, as ``file:line module imports target``."""
    return [f"{MODULES[m].relative_to(ROOT)}:{line} {m} ({LAYERS[layer_of(m)][0]}) imports {t} ({LAYERS[layer_of(t)][0]})"
            for m, out in sorted(edges.items()) for t, line in out.items() if layer_of(t) > layer_of(m)]


def test_every_module_imports_only_its_own_layer_and_those_below() -> None:
    bad = against_the_order(graph())
    assert not bad, "\n".join(bad)


def test_no_import_runs_in_a_circle() -> None:
    found = cycles(graph())
    assert not found, "\n".join(" <-> ".join(c) for c in found)


def test_the_base_package_does_not_import_the_command_line() -> None:
    out = graph()["cavex"]
    assert not [t for t in out if t.startswith("cavex.cli")], out


def test_the_checks_find_what_they_judge() -> None:
    """The checks fail on a cycle and on an upward import, and see lazy imports inside functions."""
    assert cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b": 1}, "b": {}}) == []
    edges = graph()
    assert "executive.robot.body" in edges["executive.robot.process"]  # a lazy import inside a function
    assert layer_of("sim.experiments.baselines.runner") > layer_of("sim.mission") > layer_of("executive.robot.runtime")
    assert layer_of("cavex.cli.app") > layer_of("monitor.server") > layer_of("cavex.errors")
    upward = {**edges, "planner.check": {**edges["planner.check"], "sim.world": 99}}
    assert any("planner.check (planner) imports sim.world (sim)" in line for line in against_the_order(upward))


@pytest.mark.parametrize("package", PACKAGES)
def test_no_module_imports_another_modules_private_names(package: str) -> None:
    bad = [f"{path.relative_to(ROOT)}:{line} imports {name} from {mod}"
           for module, path in MODULES.items() if module.split(".")[0] == package
           for line, mod, names in _imports(path)
           for name in names if name.startswith("_") and not name.startswith("__")]
    assert not bad, bad


def test_every_error_of_the_tree_is_defined_in_cavex_errors() -> None:
    """A class deriving from any class of the tree (by the names cavex.errors exports) lives in cavex/errors.py."""
    import cavex.errors

    tree = {name for name in cavex.errors.__all__
            if isinstance(getattr(cavex.errors, name), type) and issubclass(getattr(cavex.errors, name), cavex.errors.CavexError)}
    bad = []
    for module, path in MODULES.items():
        if module == "cavex.errors":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                bases = {b.id if isinstance(b, ast.Name) else b.attr if isinstance(b, ast.Attribute) else "" for b in node.bases}
                if bases & tree:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} class {node.name}({', '.join(sorted(bases))})")
    assert not bad, "\n".join(bad)
    assert "BrowserError" in (cavex.errors.__doc__ or "") and "Rejected" in (cavex.errors.__doc__ or "")


def test_the_layout_page_names_every_layer_and_every_package() -> None:
    """docs/architecture.md's Layout (what the README points a reader to) has a row for each layer of :data:`LAYERS`."""
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    layout = page.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in layout.splitlines() if line.startswith("| `")]
    named = {name.rstrip("/") for row in rows for name in row.split("|")[1].replace("`", "").replace(",", " ").split()}
    layers = {name.replace(".", "/") for layer in LAYERS for name in layer if not name.endswith("__main__")}
    missing = sorted(name for name in layers | set(PACKAGES)
                     if name not in named and not any(n.startswith(name + "/") for n in named))
    assert not missing, f"no row of the Layout names {missing}"
