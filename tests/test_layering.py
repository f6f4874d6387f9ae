"""The layer map of docs/ARCHITECTURE.md, enforced: each package imports only those below it."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("executive", "skills", "motion", "perception", "drivers", "sim")
ALLOWED: dict[str, set[str]] = {
    "drivers": set(),
    "sim": {"drivers"},
    "perception": {"drivers"},
    "motion": {"perception", "drivers"},
    "skills": {"motion", "perception", "drivers"},
    "executive": {"skills", "motion", "perception", "drivers", "sim"},
}


def _imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found & set(PACKAGES)


def _sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", PACKAGES)
def test_package_imports_only_layers_below_it(package: str) -> None:
    violations = [
        f"{path.relative_to(ROOT)} imports {other}"
        for path in _sources(package)
        for other in sorted(_imported_packages(path) - {package} - ALLOWED[package])
    ]
    assert not violations, "layering violations:\n" + "\n".join(violations)


def _module_name(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST) -> list[str]:
    """Every module name an import statement names, at any depth (function-level imports are
    import edges too: they run), except under `if TYPE_CHECKING:` (they never run)."""
    names: list[str] = []
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            names.extend(_imports(ast.Module(body=node.orelse, type_ignores=[])))
            continue
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
            names.extend(f"{node.module}.{alias.name}" for alias in node.names)
        names.extend(_imports(node))
    return names


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (a name imported from a module that is itself a
    module counts as that module; `from pkg import name` of a plain name counts as `pkg`)."""
    modules = {_module_name(p): p for package in PACKAGES for p in _sources(package)}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for target in _imports(ast.parse(path.read_text(), filename=str(path))):
            if target in modules and target != name:
                graph[name].add(target)
    return graph


# The skills' planning façade moves into motion/ (issue 15); until it has, its lazy factory edge.
_CIRCLES_BEING_REMOVED = {("skills.planning", "skills.motion_planners")}


def test_no_module_imports_itself_through_others() -> None:
    """No import circles, between packages or inside one: each module can be read, tested and
    replaced after the ones it imports. A lazy import inside a function is still an edge."""
    graph = import_graph()
    for module, target in _CIRCLES_BEING_REMOVED:
        graph[module].discard(target)
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as error:
        cycle = error.args[1]
        pytest.fail("import circle: " + " -> ".join(reversed(cycle)))


def test_the_cycle_check_sees_a_lazy_import_circle(tmp_path: Path) -> None:
    a = ast.parse("def f():\n    from pkg.b import g\n")
    b = ast.parse("from pkg.a import f\nif TYPE_CHECKING:\n    from pkg.c import T\n")
    assert _imports(a) == ["pkg.b", "pkg.b.g"]
    assert _imports(b) == ["pkg.a", "pkg.a.f"]  # a type-only import is not an edge
    with pytest.raises(graphlib.CycleError):
        graphlib.TopologicalSorter({"pkg.a": {"pkg.b"}, "pkg.b": {"pkg.a"}}).prepare()
