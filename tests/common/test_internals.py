"""rclpy's private internals are used in ``pam_arm_common.ros.internals`` alone, which refuses
an rclpy other than the one they were read against, and says which it found."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from pam_arm_common.ros import internals

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("pam_arm_common", "pam_arm_sim", "pam_arm_control", "pam_arm_reference",
            "pam_arm_bag", "pam_arm_live", "pam_arm_analysis", "pam_arm")
#: Private names of rclpy that this project touches, and the modules that hold rcl's C side.
PRIVATE = {"_parameter_overrides", "_state_machine", "_service_change_state", "_time_source",
           "_clock_sub", "_associated_clocks", "_last_time_set", "_subscribe_to_clock_topic",
           "_callback_type", "_get_parameter_client", "_set_parameter_client"}
C_SIDE = {"ctypes", "rclpy.impl.implementation_singleton", "rclpy._rclpy_pybind11"}


def private_uses(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and node.attr in PRIVATE:
            found.append(f"{node.lineno}: .{node.attr}")
        elif isinstance(node, ast.Constant) and node.value in PRIVATE:
            found.append(f"{node.lineno}: {node.value!r}")
        elif isinstance(node, ast.Import):
            found += [f"{node.lineno}: import {a.name}" for a in node.names if a.name in C_SIDE]
        elif isinstance(node, ast.ImportFrom) and node.module in C_SIDE:
            found.append(f"{node.lineno}: from {node.module}")
    return found


def test_no_module_but_internals_touches_rclpy_s_privates():
    offenders = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if path == Path(internals.__file__).resolve():
                continue
            uses = private_uses(path)
            if uses:
                offenders[str(path.relative_to(ROOT))] = uses
    assert offenders == {}


def test_the_check_sees_a_private_use(tmp_path):
    module = tmp_path / "node.py"
    module.write_text("import ctypes\n\ndef f(node):\n    return node._time_source, "
                      "getattr(node, '_parameter_overrides', {})\n")
    assert private_uses(module) == ["1: import ctypes", "4: ._time_source",
                                    "4: '_parameter_overrides'"]


def test_the_rclpy_installed_is_the_one_the_internals_were_read_against():
    assert internals.installed_rclpy_version() == internals.RCLPY_VERSION == "7.1.6"
    internals.check_rclpy_version("7.1.6")


@pytest.mark.parametrize("found, said", [("9.0.1", "rclpy 9.0.1 is installed"),
                                         (None, "rclpy of an unknown version is installed")])
def test_another_rclpy_is_refused_with_the_version_found(found, said):
    with pytest.raises(ImportError, match=said) as refused:
        internals.check_rclpy_version(found)
    assert "ros-rclpy==7.1.6" in str(refused.value)
