"""Imports run down the layers, and no module imports itself back (docs/developing.md, Layers).

Every ``import`` and ``from ... import`` in ``pipeline/`` counts, wherever it stands: at module
level, inside a function (a lazy import still ties the modules together) and under
``if TYPE_CHECKING:``. Relative imports are resolved against the importing module's package;
``from pkg import name`` counts as an import of ``pkg.name`` when that is a module, else of
``pkg``. Imports by computed name (``importlib.import_module``: the kind registry, the CLI's
command table, the codec) are invisible to ``ast`` and not checked.

The layer of a module is that of the most specific prefix in ``LAYERS`` (the package root
``pipeline`` itself is matched exactly, never as a prefix). An import is an upward import when
the imported module's layer is higher than the importer's. ``ALLOWED`` lists today's upward
imports and the imports that close a cycle; the cycle check runs on the graph without them, and
an entry that no longer runs upward or closes a cycle fails the test, so the list only shrinks.
"""

from __future__ import annotations

import ast
from collections import deque
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "pipeline"

#: module prefix -> layer, lowest first; a module may import from its own layer and below.
LAYERS: dict[str, int] = {
    # 1 core: errors, atomic writes, progress, rotations, clock mapping, labels, TOML, units
    "pipeline._version": 1,
    "pipeline.core": 1,
    # 2 config: the protocol-schema machinery, the study folder's layout
    "pipeline.config": 2,
    # 3 recordings and the robot (device) models
    "pipeline.recording": 3,
    "pipeline.robot": 3,
    # 4 stages, statistics library, results-table contract, reporting toolkit, synth toolkit,
    # acquisition
    "pipeline.stages": 4,
    "pipeline.stats": 4,
    "pipeline.results": 4,
    "pipeline.reporting": 4,
    "pipeline.robot.report": 4,  # the device report, built on the reporting toolkit
    "pipeline.synth": 4,
    "pipeline.acquisition": 4,
    # 5 runner framework: plan, trial guard, executors, parts, store (+codec), manifest
    "pipeline.runner": 5,
    # 6 what a kind author imports
    "pipeline.kinds.base": 6,
    "pipeline.kinds.api": 6,
    # 7 the kinds; they never import one another (test_kinds_do_not_import_each_other)
    "pipeline.kinds.shoulder": 7,
    "pipeline.kinds.armswing": 7,
    # the facade's analyse_trial: it loads any kind's protocol (the registry) to refuse it
    "pipeline.kinds.shoulder.one_trial": 10,
    # 8 the registry with load_protocol, the importers and exporters, the protocol reference
    "pipeline.kinds": 8,
    "pipeline.importers": 8,
    "pipeline.export": 8,
    "pipeline.export.staging": 4,  # the export folder and result types, for the kinds' exports
    # 9 run_study: any kind through the registry
    "pipeline.runner.study": 9,
    # 10 facade, CLI, commands
    "pipeline": 10,
    "pipeline.cli": 10,
    "pipeline.commands": 10,
}

#: Upward imports and imports that close a cycle, each with the reason it is still there. Empty
#: since the package-per-kind layout (issue #29); test_allow_list_is_empty keeps it so.
ALLOWED: list[tuple[str, str, str]] = []

#: The kinds' packages: none imports another (a kind is one package, docs/developing.md).
KIND_PACKAGES = ("pipeline.kinds.shoulder", "pipeline.kinds.armswing")


# --------------------------------------------------------------------------------------------
# The import graph


def module_names(root: Path, package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under ``root/package``."""
    found = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def _imported_names(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The dotted names one import statement asks for, relative imports resolved."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if not isinstance(node, ast.ImportFrom):
        return []
    base = node.module or ""
    if node.level:
        package = module.split(".") if is_package else module.split(".")[:-1]
        package = package[: len(package) - (node.level - 1)]
        base = ".".join(package + ([node.module] if node.module else []))
    return [f"{base}.{alias.name}" for alias in node.names] + [base]


def _statements(body: list) -> list[ast.AST]:
    """Every statement of a body, nested ones included (imports are statements: no need to
    walk the expressions, which are most of the tree)."""
    found = []
    for node in body:
        found.append(node)
        for name in ("body", "orelse", "finalbody", "handlers", "cases"):
            children = getattr(node, name, None)
            if isinstance(children, list):
                found.extend(_statements(children))
    return found


def import_graph(root: Path, package: str) -> dict[tuple[str, str], tuple[Path, list[int]]]:
    """(importer, imported) -> (file, lines of every import between the two package modules).

    ``from a import b`` is an import of module ``a.b`` if it exists, else of ``a``; a name below
    a module (``import a.b.C`` style) counts as an import of the deepest existing module.
    """
    modules = module_names(root, package)
    edges: dict[tuple[str, str], tuple[Path, list[int]]] = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        is_package = path.name == "__init__.py"
        for node in _statements(tree.body):
            names = _imported_names(node, module, is_package)
            if isinstance(node, ast.ImportFrom):  # a from-import names modules, else its base
                submodules = [n for n in names[:-1] if n in modules]
                names = (
                    submodules if len(submodules) == len(names) - 1 else [*submodules, names[-1]]
                )
            for name in names:
                while name not in modules and "." in name:
                    name = name.rsplit(".", 1)[0]
                if name not in modules or name == module:
                    continue
                lines = edges.setdefault((module, name), (path, []))[1]
                if node.lineno not in lines:
                    lines.append(node.lineno)
    return edges


def layer_of(module: str, layers: dict[str, int], package: str = PACKAGE) -> int | None:
    """The layer of the most specific prefix of ``module`` (the package root: exact only)."""
    best = None
    for prefix, layer in layers.items():
        matches = module == prefix or (prefix != package and module.startswith(prefix + "."))
        if matches and (best is None or len(prefix) > len(best[0])):
            best = (prefix, layer)
    return None if best is None else best[1]


def upward_imports(edges, layers, package: str = PACKAGE) -> set[tuple[str, str]]:
    """The imports whose imported module sits on a higher layer than the importer."""
    layer = {m: layer_of(m, layers, package) for edge in edges for m in edge}
    return {
        (a, b)
        for a, b in edges
        if layer[a] is not None and layer[b] is not None and layer[b] > layer[a]
    }


def strongly_connected(nodes, edges) -> list[list[str]]:
    """Components of more than one module (Tarjan, iterative), each sorted."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b in sorted(edges):
        succ[a].append(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(succ):
        if start in index:
            continue
        work = [(start, iter(succ[start]))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        component.append(top)
                        if top == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(succ[child])))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return sorted(found)


def shortest_cycle(start: str, edges) -> list[str]:
    """The modules of a shortest import cycle through ``start``, in import order."""
    succ: dict[str, list[str]] = {}
    for a, b in sorted(edges):
        succ.setdefault(a, []).append(b)
    parent: dict[str, str] = {}
    queue = deque([start])
    while queue:
        node = queue.popleft()
        for child in succ.get(node, []):
            if child == start:
                path = [node]
                while path[-1] != start:
                    path.append(parent[path[-1]])
                return path[::-1]
            if child not in parent:
                parent[child] = node
                queue.append(child)
    return []


def cycles(edges) -> list[list[str]]:
    """One shortest cycle through each module of each cyclic component, duplicates dropped."""
    nodes = {m for edge in edges for m in edge}
    found = []
    seen = set()
    for component in strongly_connected(nodes, edges):
        inside = {(a, b) for a, b in edges if a in component and b in component}
        for module in component:
            cycle = shortest_cycle(module, inside)
            turn = cycle.index(min(cycle))
            key = tuple(cycle[turn:] + cycle[:turn])
            if key not in seen:
                seen.add(key)
                found.append(list(key))
    return found


def _where(edges, a: str, b: str) -> str:
    path, lines = edges[(a, b)]
    where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    return f"{where}:{','.join(map(str, lines))}"


# --------------------------------------------------------------------------------------------
# The checks on pipeline/

ALLOWED_EDGES = {(a, b) for a, b, _ in ALLOWED}


@pytest.fixture(scope="module")
def edges():
    return import_graph(ROOT, PACKAGE)


def test_every_module_has_a_layer():
    missing = [m for m in module_names(ROOT, PACKAGE) if layer_of(m, LAYERS) is None]
    assert not missing, f"modules without a layer in LAYERS: {', '.join(missing)}"


def test_allow_list_is_empty():
    assert ALLOWED == [], "the layers hold without exceptions: fix the import, do not list it"


def test_kinds_do_not_import_each_other(edges):
    def kind_of(module: str) -> str | None:
        return next((k for k in KIND_PACKAGES if module == k or module.startswith(k + ".")), None)

    crossing = sorted(
        (a, b) for a, b in edges if kind_of(a) and kind_of(b) and kind_of(a) != kind_of(b)
    )
    assert not crossing, "kinds importing another kind:\n" + "\n".join(
        f"{_where(edges, a, b)}: {a} imports {b}" for a, b in crossing
    )


def test_allow_list_is_well_formed():
    assert len(ALLOWED_EDGES) == len(ALLOWED), "an import is listed twice in ALLOWED"
    assert all(reason.strip() for _, _, reason in ALLOWED), "every ALLOWED entry needs a reason"


def test_imports_run_down_the_layers(edges):
    upward = sorted(upward_imports(edges, LAYERS) - ALLOWED_EDGES)
    assert not upward, "imports running up the layers:\n" + "\n".join(
        f"{_where(edges, a, b)}: {a} (layer {layer_of(a, LAYERS)}) imports {b} "
        f"(layer {layer_of(b, LAYERS)})"
        for a, b in upward
    )


def test_no_import_cycles(edges):
    found = cycles({e: w for e, w in edges.items() if e not in ALLOWED_EDGES})
    assert not found, "import cycles:\n" + "\n".join(
        " -> ".join([*cycle, cycle[0]])
        + "\n"
        + "\n".join(
            f"    {_where(edges, a, b)}: {a} imports {b}"
            for a, b in zip(cycle, [*cycle[1:], cycle[0]], strict=True)
        )
        for cycle in found
    )


def test_allow_list_only_shrinks(edges):
    """An entry is still needed while its import exists and runs upward or closes a cycle."""
    upward = upward_imports(edges, LAYERS)
    in_cycle = {
        (a, b)
        for component in strongly_connected({m for e in edges for m in e}, edges)
        for a, b in edges
        if a in component and b in component
    }
    stale = [(a, b) for a, b, _ in ALLOWED if (a, b) not in upward | in_cycle]
    assert not stale, "ALLOWED entries no longer needed (delete them):\n" + "\n".join(
        f"{a} -> {b}" + ("" if (a, b) in edges else " (no such import)") for a, b in stale
    )


# --------------------------------------------------------------------------------------------
# The checker itself, on a made-up package


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_checker_sees_lazy_type_checking_and_relative_imports(tmp_path):
    _write(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/low.py": "def f():\n    from pkg.high import g\n",
            "pkg/high.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
            "    from .sub import deep\n",
            "pkg/sub/__init__.py": "from .. import low\n",
            "pkg/sub/deep.py": "from . import other\nimport pkg.low.f\n",
            "pkg/sub/other.py": "from ..high import name_in_high\n",
        },
    )
    edges = import_graph(tmp_path, "pkg")
    assert set(edges) == {
        ("pkg.low", "pkg.high"),
        ("pkg.high", "pkg.sub.deep"),
        ("pkg.sub", "pkg.low"),
        ("pkg.sub.deep", "pkg.sub.other"),
        ("pkg.sub.deep", "pkg.low"),
        ("pkg.sub.other", "pkg.high"),
    }
    assert edges[("pkg.low", "pkg.high")][1] == [2]
    layers = {"pkg": 9, "pkg.low": 1, "pkg.high": 2, "pkg.sub": 3, "pkg.sub.deep": 2}
    assert layer_of("pkg.sub.other", layers, "pkg") == 3
    assert layer_of("pkg.lower", layers, "pkg") is None  # the root is no prefix
    assert upward_imports(edges, layers, "pkg") == {
        ("pkg.low", "pkg.high"),
        ("pkg.sub.deep", "pkg.sub.other"),
    }
    assert cycles(edges) == [
        ["pkg.high", "pkg.sub.deep", "pkg.low"],
        ["pkg.high", "pkg.sub.deep", "pkg.sub.other"],
    ]
