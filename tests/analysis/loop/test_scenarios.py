"""The scenarios' facts (pam_arm_analysis.loop.scenarios, loop.metrics): each written once and
read from its home by every module that needs it."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

from pam_arm_analysis.loop import metrics, runs, simulate
from pam_arm_analysis.loop.scenarios import (
    NODE_CONFIGS,
    PAPER_DURATIONS,
    PAPER_SCENARIOS,
    RIG_CONTROLLER,
    RIG_LEVELS,
    Scenario,
)
from pam_arm_analysis.sweeps import sweep_spec
from pam_arm_common.names import CONTROLLER_NODE, PLANT_NODE, REFERENCE_NODE
from pam_arm_sim.model import TABLE_2

ANALYSIS = Path(metrics.__file__).resolve().parents[1]


def _default(function, name: str):
    return inspect.signature(function).parameters[name].default


def test_the_paper_runs_last_the_papers_durations():
    for s in PAPER_SCENARIOS:
        assert s.plant.duration == PAPER_DURATIONS[s.reference.profile]
    assert PAPER_DURATIONS == {"sines": 100.0, "steps": 60.0}
    assert sweep_spec.DEFAULT_DURATION is PAPER_DURATIONS


def test_settle_has_one_home_that_every_default_reads():
    assert metrics.SETTLE == 10.0
    for function in (metrics.compute, metrics.tracking_error, simulate.simulate_batch):
        assert _default(function, "settle") is metrics.SETTLE
    assert sweep_spec.DEFAULT_SETTLE is metrics.SETTLE


def test_p0_is_table_2s_and_the_rig_levels_limit_the_valves_there():
    assert metrics.P0 == TABLE_2.P0b == TABLE_2.P0t == 400.0
    assert _default(metrics.compute, "p0") is metrics.P0
    assert _default(simulate.simulate_batch, "p0") is metrics.P0
    limits = [v["delta_p_limit"] for table in (RIG_LEVELS, RIG_CONTROLLER)
              for v in table.values() if "delta_p_limit" in v]
    assert len(limits) == 6 and all(limit is metrics.P0 for limit in limits)


def test_node_configs_is_the_one_mapping_of_node_to_config():
    assert list(NODE_CONFIGS) == [PLANT_NODE, REFERENCE_NODE, CONTROLLER_NODE]
    assert sweep_spec.NODES is NODE_CONFIGS
    configs = Scenario().configs()
    assert list(configs) == list(NODE_CONFIGS)
    assert all(isinstance(configs[node], cls) for node, cls in NODE_CONFIGS.items())
    assert list(Scenario().parameters()) == list(NODE_CONFIGS)
    assert "NODE_CONFIGS = " not in Path(runs.__file__).read_text()


def _literals(tree: ast.AST) -> list[tuple[int, str]]:
    """Where a module writes P0, settle or the paper's durations as a number of its own."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and type(node.value) is float and node.value == 400.0:
            found.append((node.lineno, "P0 = 400"))
        if isinstance(node, ast.arguments):
            named = node.args[len(node.args) - len(node.defaults):] + node.kwonlyargs
            values = node.defaults + [d for d in node.kw_defaults]
            found += [(a.lineno, "settle = 10") for a, d in zip(named, values)
                      if a.arg == "settle" and isinstance(d, ast.Constant) and d.value == 10.0]
        if isinstance(node, ast.Dict) and any(isinstance(k, ast.Constant) and k.value == "sines"
                                              and isinstance(v, ast.Constant)
                                              for k, v in zip(node.keys, node.values)):
            found.append((node.lineno, "the paper's durations"))
    return found


def test_no_module_of_the_analysis_writes_the_facts_again():
    homes = {"loop/scenarios.py": {"the paper's durations"}}
    found = [f"{path.relative_to(ANALYSIS)}:{line}: {what}"
             for path in sorted(ANALYSIS.rglob("*.py"))
             for line, what in _literals(ast.parse(path.read_text()))
             if what not in homes.get(str(path.relative_to(ANALYSIS)), ())]
    assert found == []
