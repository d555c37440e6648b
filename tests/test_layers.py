"""Imports run one way through the packages (docs/contracts.md, "Layout"): every import of
every module, function-level imports included, is read with ``ast`` and checked against the
order, so that a package cycle cannot creep back in."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Each package → the project packages (or single modules) it may import. Everything else of
#: the project is forbidden to it; third-party imports are not checked here.
ALLOWED = {
    "pam_arm_common": set(),
    "pam_arm_sim": {"pam_arm_common"},
    "pam_arm_control": {"pam_arm_common", "pam_arm_sim.model"},
    "pam_arm_reference": {"pam_arm_common"},
    "pam_arm_bag": {"pam_arm_common"},
    "pam_arm_live": {"pam_arm_common", "pam_arm_sim.model", "pam_arm_bag"},
    "pam_arm_analysis": {"pam_arm_common", "pam_arm_sim", "pam_arm_control", "pam_arm_reference",
                         "pam_arm_bag", "pam_arm_live"},
    "pam_arm": {"pam_arm_common", "pam_arm_sim", "pam_arm_control", "pam_arm_reference",
                "pam_arm_bag", "pam_arm_live", "pam_arm_analysis"},
}
PACKAGES = tuple(ALLOWED)


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in a file, nested ones included; a relative
    import counts as one of the file's own package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = path.parent.name
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                out.append((node.lineno, package + ("." + node.module if node.module else "")))
            elif node.module in PACKAGES:
                # ``from pam_arm_sim import model`` imports the module pam_arm_sim.model.
                out += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
            else:
                out.append((node.lineno, node.module))
    return out


def owner(module: str) -> str | None:
    """The project package a dotted module belongs to, or None for a third-party one."""
    top = module.split(".")[0]
    return top if top in ALLOWED else None


def permitted(package: str, module: str) -> bool:
    target = owner(module)
    if target is None or target == package:
        return True
    return any(module == a or module.startswith(a + ".") for a in ALLOWED[package])


def violations(root: Path) -> list[str]:
    found = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            for line, module in imports(path):
                if not permitted(package, module):
                    found.append(f"{path.relative_to(root)}:{line}: {package} imports {module}")
    return found


def test_every_package_exists():
    for package in PACKAGES:
        assert (ROOT / package / "__init__.py").is_file(), package


def test_imports_run_one_way():
    assert violations(ROOT) == []


def test_the_check_sees_a_wrong_import_inside_a_function(tmp_path):
    for package in PACKAGES:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "pam_arm_sim" / "plant.py").write_text(
        "from pam_arm_common import names\n\n"
        "def f():\n    from pam_arm_control.law import Csmc\n    return Csmc\n")
    (tmp_path / "pam_arm_control" / "law.py").write_text(
        "from pam_arm_sim import model\nfrom pam_arm_sim import plant\nimport pam_arm_sim.node\n")
    (tmp_path / "pam_arm_bag" / "reader.py").write_text("from . import writer\n")
    assert violations(tmp_path) == [
        "pam_arm_sim/plant.py:4: pam_arm_sim imports pam_arm_control.law",
        "pam_arm_control/law.py:2: pam_arm_control imports pam_arm_sim.plant",
        "pam_arm_control/law.py:3: pam_arm_control imports pam_arm_sim.node",
    ]


@pytest.mark.parametrize("package, module, ok", [
    ("pam_arm_control", "pam_arm_sim.model", True),
    ("pam_arm_control", "pam_arm_sim.plant", False),
    ("pam_arm_control", "pam_arm_sim", False),
    ("pam_arm_reference", "pam_arm_control.law", False),
    ("pam_arm_bag", "pam_arm_common.names", True),
    ("pam_arm_common", "pam_arm_sim.model", False),
    ("pam_arm", "pam_arm_analysis.paper.report", True),
    ("pam_arm_analysis", "pam_arm.cli", False),
    ("pam_arm_sim", "numpy", True),
])
def test_the_order(package, module, ok):
    assert permitted(package, module) is ok
