"""No import cycle between the modules of a package (function-level and ``TYPE_CHECKING``
imports included): a module that needs another's names for its annotations only says what it
needs in a ``Protocol`` of its own. Checked in the packages listed in :data:`CHECKED`."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ("pam_arm_common", "pam_arm_sim", "pam_arm_control", "pam_arm_reference",
           "pam_arm_bag", "pam_arm_live", "pam_arm_analysis", "pam_arm")


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def graph(root: Path, packages=CHECKED) -> dict[str, set[str]]:
    """Module → the project modules it imports."""
    paths = {module_name(p, root): p
             for package in packages for p in (root / package).rglob("*.py")}
    edges: dict[str, set[str]] = {}
    for name, path in paths.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                found |= {f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in paths
                          else node.module for a in node.names}
        edges[name] = {m for m in found if m in paths and m != name}
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle_between_modules():
    assert cycles(graph(ROOT)) == []


def test_the_check_sees_a_cycle_through_type_checking(tmp_path):
    package = tmp_path / "pam_arm_control"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "law.py").write_text("from pam_arm_control.conditions import check\n")
    (package / "conditions.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
        "    from pam_arm_control.law import SuperTwisting\n")
    assert cycles(graph(tmp_path, ("pam_arm_control",))) == [
        ["pam_arm_control.conditions", "pam_arm_control.law"]]
