"""Each package's ``__init__`` offers the handful of names a user imports, and importing a
package whose pure part needs no rclpy does not start it (its nodes are imported apart)."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

PURE = ("pam_arm_common", "pam_arm_sim", "pam_arm_control", "pam_arm_reference", "pam_arm_bag")


@pytest.mark.parametrize("package", PURE)
def test_importing_the_package_imports_no_rclpy(package):
    code = f"import sys, {package}; print(sorted(m for m in sys.modules if m.startswith('rclpy')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("package", PURE)
def test_every_name_offered_is_there(package):
    module = importlib.import_module(package)
    assert module.__all__ and all(hasattr(module, name) for name in module.__all__)


def test_a_user_s_first_imports_close_the_loop_for_a_step():
    from pam_arm_control import ControllerConfig, make_controller
    from pam_arm_reference import ReferenceConfig, make_reference
    from pam_arm_sim import Plant, PlantConfig, preset

    plant, reference = Plant.from_config(PlantConfig()), make_reference(ReferenceConfig())
    controller = make_controller(ControllerConfig(), preset("paper"))
    *_, delta_p = controller.update(plant.q, plant.qdot, *reference(plant.t), 0.0)
    plant.step(delta_p)
    assert plant.k == 1 and delta_p != 0.0
