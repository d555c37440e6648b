"""The public names of pam_arm_analysis: what a user imports from the package itself, and an
import that stays light (no matplotlib, scipy, pyarrow, dask or rclpy until asked for)."""

from __future__ import annotations

import subprocess
import sys

import pam_arm_analysis
from pam_arm_analysis import loop, paper
from pam_arm_analysis.loop.runs import read_run
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import simulate
from pam_arm_analysis.paper.report import reproduce

HEAVY = ("matplotlib", "scipy", "pyarrow", "dask", "rclpy")


def test_a_user_imports_the_loop_from_the_package():
    from pam_arm_analysis import Scenario as scenario_class
    from pam_arm_analysis import metrics
    from pam_arm_analysis import read_run as reader
    from pam_arm_analysis import reproduce as writer
    from pam_arm_analysis import simulate as loop_function

    assert (scenario_class, loop_function, reader, writer) == (Scenario, simulate, read_run,
                                                               reproduce)
    run = loop_function(Scenario.paper("sta", "steps"), steps=50)
    assert metrics.compute(run, settle=0.0).duration == 0.05
    assert paper.reproduce is reproduce


def test_every_name_of_every_all_is_there():
    for package in (pam_arm_analysis, loop, paper):
        for name in package.__all__:
            assert getattr(package, name) is not None


def test_importing_the_package_loads_nothing_heavy():
    code = ("import sys, pam_arm_analysis; "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
