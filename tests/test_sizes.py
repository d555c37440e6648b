"""Small rooms (issue 16): no module over 400 lines, no function over 80 (docstring included),
no folder holding more than 12 modules directly, in every package of the project."""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted(p for p in ROOT.glob("pam_arm*/**/*.py"))


def test_the_packages_are_read():
    assert len(MODULES) > 100  # the glob finds the project, not an empty tree


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_over_400_lines_and_no_function_over_80(path):
    text = path.read_text()
    assert len(text.splitlines()) <= 400
    long = [f"{node.name}: {node.end_lineno - node.lineno + 1} lines"
            for node in ast.walk(ast.parse(text))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > 80]
    assert long == []


def test_no_folder_holds_more_than_12_modules():
    folders = Counter(p.parent.relative_to(ROOT) for p in MODULES if p.name != "__init__.py")
    assert {str(f): n for f, n in folders.items() if n > 12} == {}
