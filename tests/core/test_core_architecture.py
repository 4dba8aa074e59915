"""The direction of dependency: the core (``paloc``) never imports the service
(``paloc_server``), and neither package has an import cycle.

Read from the source (every module's AST, imports inside functions included), not from
``sys.modules``, so an import that only a rare code path reaches is caught too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = {"paloc": REPO / "worker" / "paloc", "paloc_server": REPO / "server" / "paloc_server"}


def module_files() -> dict[str, Path]:
    """Dotted module name -> source file, for both packages."""
    modules = {}
    for root in PACKAGES.values():
        for path in sorted(root.rglob("*.py")):
            parts = list(path.relative_to(root.parent).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imported_names(module: str, path: Path, runtime_only: bool = False) -> set[str]:
    """Every dotted name ``module`` imports: ``import``/``from`` statements anywhere in the
    file and ``__import__``/``importlib.import_module`` calls with a literal name. With
    ``runtime_only``, imports under ``if TYPE_CHECKING:`` are left out."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skipped: set[int] = set()
    if runtime_only:
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and _is_type_checking(node):
                skipped.update(id(inner) for child in node.body for inner in ast.walk(child))
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    names: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolved against this module's package
                parent = package[: len(package) - node.level + 1]
                base = ".".join([*parent, base] if base else parent)
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func
            called = func.id if isinstance(func, ast.Name) else getattr(func, "attr", "")
            if called in ("__import__", "import_module") and isinstance(node.args[0].value, str):
                names.add(node.args[0].value)
    return names


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports at run time (the longest known prefix)."""
    modules = module_files()

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for module, path in modules.items():
        targets = {known(name) for name in imported_names(module, path, runtime_only=True)}
        graph[module] = {t for t in targets if t and t != module}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_the_core_imports_nothing_of_the_server() -> None:
    offenders = [
        f"{path.relative_to(REPO)}: {name}"
        for module, path in module_files().items()
        if module.split(".")[0] == "paloc"
        for name in sorted(imported_names(module, path))
        if name.split(".")[0] == "paloc_server"
    ]
    assert not offenders, offenders


def test_the_core_names_no_server_module() -> None:
    """Not even as a string: a subprocess's ``-m paloc_server...`` or an entry point."""
    offenders = [
        f"{path.relative_to(REPO)}: {node.value}"
        for module, path in module_files().items()
        if module.split(".")[0] == "paloc"
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and node.value.startswith("paloc_server")
    ]
    assert not offenders, offenders


# what each package of the core may import (besides itself): the ground floor (core, errors)
# imports nothing, io only the ground floor, the rest sits on io; the viewer, a tool, may also
# score (it colours a SLAM result by the errors ``paloc eval`` reports); export delivers a run's
# files, so it sits on io like the engine
LAYERS = {
    "paloc.errors": set(),
    "paloc.core": {"paloc.errors"},
    "paloc.io": {"paloc.core", "paloc.errors"},
    "paloc.sim": {"paloc.core", "paloc.errors", "paloc.io"},
    "paloc.engine": {"paloc.core", "paloc.errors", "paloc.io"},
    "paloc.eval": {"paloc", "paloc.core", "paloc.errors", "paloc.io"},
    "paloc.export": {"paloc.core", "paloc.errors", "paloc.io"},
    "paloc.viewer": {"paloc.core", "paloc.errors", "paloc.io", "paloc.eval"},
}


def test_the_core_packages_sit_on_the_ground_floor() -> None:
    """No arrow from a lower package to a higher one: io reads and writes the ground floor's
    types and never evaluates, the engine never imports the evaluation, and so on."""
    modules = module_files()
    wrong = []
    for module, path in modules.items():
        package = ".".join(module.split(".")[:2])
        if package not in LAYERS:
            continue
        for name in imported_names(module, path):
            target = ".".join(name.split(".")[:2])
            inside = target in {*LAYERS, "paloc"} and target != package
            if inside and target not in LAYERS[package]:
                wrong.append(f"{module} -> {name}")
    assert not wrong, wrong


def test_no_import_cycle() -> None:
    """No cycle between the modules of ``paloc`` and ``paloc_server``. An edge per import:
    ``import x.y`` is one to ``x.y``, ``from x import y`` one to ``x`` and, when ``y`` is a
    submodule, one to ``x.y`` too. Imports inside functions count as well (an import cycle
    that only a rare call closes still fails that call); those under ``if TYPE_CHECKING:``
    do not, as they never run."""
    assert cycles(import_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def package_graph(top: str) -> dict[str, set[str]]:
    """``import_graph`` within ``top`` with every module folded into its package: ``top.X``
    for the subpackage or the top-level module X, ``top`` for the package's own
    ``__init__``."""
    graph: dict[str, set[str]] = {}
    for module, targets in import_graph().items():
        if module.split(".")[0] != top:
            continue
        source = ".".join(module.split(".")[:2])
        inside = {".".join(t.split(".")[:2]) for t in targets if t.split(".")[0] == top}
        graph.setdefault(source, set()).update(inside - {source})
    return graph


@pytest.mark.parametrize("top", PACKAGES)
def test_no_package_cycle(top: str) -> None:
    """No cycle between the packages either (``jobs`` -> ``services`` -> ``jobs``), though
    each module alone may be acyclic: a package is understood, and replaced, as a whole."""
    assert cycles(package_graph(top)) == []


# the service's floors, lowest first: a package imports its own floor and those below, never
# one above. The ground floor is core (settings, database, security, storage); then the
# models, the API's shapes and helpers that import nothing of the service; crud (every query)
# and what needs no more than the models; the logic and the workers; the HTTP API; and what
# starts them. ``paloc_server`` itself is the package's ``__init__`` (it imports nothing).
SERVER_FLOORS = [
    {"paloc_server", "paloc_server.core"},
    {
        "paloc_server.models",
        "paloc_server.schemas",
        "paloc_server.filenames",
        "paloc_server.redact",
        "paloc_server.proxy",
        "paloc_server.spooling",
    },
    {"paloc_server.crud", "paloc_server.migrations", "paloc_server.sign_in", "paloc_server.client"},
    {
        "paloc_server.services",
        "paloc_server.benchmark",
        "paloc_server.jobs",
        "paloc_server.bootstrap",
    },
    {"paloc_server.api"},
    {"paloc_server.app", "paloc_server.commands", "paloc_server.cli", "paloc_server.settings_doc"},
]


def test_the_service_packages_sit_on_their_floors() -> None:
    """Every import of the service points down or sideways (imports inside functions and
    under ``if TYPE_CHECKING:`` included): core imports no model, crud no service, nothing
    below the API imports it."""
    floor = {package: i for i, packages in enumerate(SERVER_FLOORS) for package in packages}
    modules = module_files()
    unplaced = sorted({".".join(m.split(".")[:2]) for m in modules if m.startswith("paloc_server")})
    assert [p for p in unplaced if p not in floor] == [], "put new packages on a floor"
    wrong = set()
    for module, path in modules.items():
        source = ".".join(module.split(".")[:2])
        if source not in floor:
            continue
        for name in imported_names(module, path):
            target = ".".join(name.split(".")[:2])
            if floor.get(target, -1) > floor[source]:
                wrong.add(f"{module} -> {target}")
    assert not wrong, sorted(wrong)


def test_no_test_file_imports_another() -> None:
    """Shared test code lives in ``tests/helpers``; a test file is never imported."""
    offenders = []
    for path in sorted((REPO / "tests").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            offenders += [
                f"{path.relative_to(REPO)}: {n}"
                for n in names
                if n.split(".")[0].startswith("test_")
            ]
    assert not offenders, offenders
