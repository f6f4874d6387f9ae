"""The layer map of docs/ARCHITECTURE.md, enforced: each package imports only those below it."""

from __future__ import annotations

import ast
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
