"""The sweeps' modules: no import cycle between them (function-level imports included), none
over 400 lines, no function over 80."""

from __future__ import annotations

import ast
from pathlib import Path

import pam_arm_analysis.sweeps

ROOT = Path(pam_arm_analysis.sweeps.__file__).parent
PACKAGE = "pam_arm_analysis.sweeps"


def _trees() -> dict[str, ast.Module]:
    return {p.stem: ast.parse(p.read_text(), filename=str(p)) for p in sorted(ROOT.glob("*.py"))}


def _imports(tree: ast.Module) -> set[str]:
    """The modules of the package that ``tree`` imports, anywhere in it."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module.startswith(PACKAGE + "."):
                out.add(node.module.split(".")[2])
            elif node.module == PACKAGE:
                out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[2] for a in node.names
                       if a.name.startswith(PACKAGE + "."))
    return out


def test_no_module_of_the_sweeps_imports_one_that_imports_it_back():
    graph = {name: _imports(tree) for name, tree in _trees().items()}
    assert graph["tune"] and graph["tune_output"]  # the graph is read at all

    def reaches(start: str, goal: str, seen: set) -> bool:
        for nxt in graph.get(start, ()):
            if nxt == goal or (nxt not in seen and reaches(nxt, goal, seen | {nxt})):
                return True
        return False

    assert [name for name in graph if reaches(name, name, {name})] == []


def test_no_module_over_400_lines_and_no_function_over_80():
    for name, tree in _trees().items():
        assert len((ROOT / f"{name}.py").read_text().splitlines()) <= 400, name
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                assert node.end_lineno - node.lineno + 1 <= 80, f"{name}.{node.name}"
