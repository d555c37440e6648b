"""Bad parameters (issue 5, item 1), at start-up (``-p`` arguments and YAML files) and at
run time: refused with a reason, the old value kept; a node that refuses its start values
ends with one line and leaves nothing behind.
"""

from __future__ import annotations

import gc
import importlib
import math
import subprocess
import sys

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from pam_arm import graph
from pam_arm_common.names import CONTROLLER_NODE, PLANT_NODE, REFERENCE_NODE
from pam_arm_common.ros.process import StartupError
from pam_arm_common.schema import specs
from pam_arm_control.node import ControllerNode
from pam_arm_control.node import main as controller_main
from pam_arm_reference.node import ReferenceNode
from pam_arm_sim.node import PlantNode

#: (node, parameter, bad value, words the reason must hold: the parameter, value and rule)
RUNTIME_CASES = [
    ("pam_arm_controller", "law", "pid", ["law = 'pid'", "must be one of csmc, sta"]),
    ("pam_arm_controller", "law", "", ["law = ''", "must be one of csmc, sta"]),
    ("pam_arm_controller", "csmc.gain", -1.0, ["csmc.gain = -1.0", ">= 0"]),
    ("pam_arm_controller", "sta.gain", -2.0, ["sta.gain = -2.0", ">= 0"]),
    ("pam_arm_controller", "sta.integral_gain", -0.5, ["sta.integral_gain = -0.5", ">= 0"]),
    ("pam_arm_controller", "surface_slope", 0.0, ["surface_slope = 0.0", "> 0"]),
    ("pam_arm_controller", "sta.exponent", 0.0, ["sta.exponent = 0.0", "> 0 and <= 0.5"]),
    ("pam_arm_controller", "sta.exponent", 0.51, ["sta.exponent", "Max: 0.5", "value: 0.51"]),
    ("pam_arm_controller", "sta.exponent", -0.1, ["sta.exponent", "Min: 0.0", "value: -0.1"]),
    ("pam_arm_controller", "csmc.gain", math.nan, ["csmc.gain = nan", "must be finite"]),
    ("pam_arm_controller", "reference_timeout", -1.0, ["reference_timeout = -1.0", "> 0"]),
    ("pam_arm_controller", "model", "toy", ["model = 'toy'", "must be one of"]),
    ("pam_arm_controller", "csmc.boundary_layer", -0.1, ["csmc.boundary_layer = -0.1", ">= 0"]),
    ("pam_arm_controller", "delta_p_limit", -1.0, ["delta_p_limit = -1.0", ">= 0"]),
    ("pam_arm_controller", "velocity_source", "encoder",
     ["velocity_source = 'encoder'", "must be one of measured, differentiator"]),
    ("pam_arm_controller", "differentiator.lipschitz", 0.0,
     ["differentiator.lipschitz = 0.0", "> 0"]),
    ("pam_arm_controller", "asta.mu", -0.01, ["asta.mu = -0.01", "> 0"]),
    ("pam_arm_controller", "asta.initial_gain", math.nan, ["asta.initial_gain = nan", "finite"]),
    # Wrong types: rclpy refuses against the declared type (its reason names the types).
    ("pam_arm_controller", "sta.gain", "fast", ["Wrong parameter type", "DOUBLE", "STRING"]),
    ("pam_arm_controller", "law", 3, ["Wrong parameter type", "STRING", "INTEGER"]),
    ("pam_arm_controller", "csmc.gain", [1.0, 2.0], ["Wrong parameter type", "DOUBLE_ARRAY"]),
    ("pam_arm_sim", "dt", 0.0, ["read-only", "dt"]),
    ("pam_arm_sim", "dt", -0.001, ["read-only", "dt"]),
    ("pam_arm_sim", "mode", "lockstep", ["read-only", "mode"]),
    ("pam_arm_sim", "command_timeout", 0.0, ["command_timeout = 0.0", "> 0"]),
    ("pam_arm_sim", "uncertainty", 0.9, ["uncertainty", "Max: 0.5", "value: 0.9"]),
    ("pam_arm_sim", "delta_p_limit", -5.0, ["delta_p_limit = -5.0", ">= 0"]),
    ("pam_arm_sim", "command_delay", 0.0015, ["command_delay = 0.0015",
                                              "whole number of steps of dt = 0.001 s"]),
    ("pam_arm_sim", "model", "toy", ["model = 'toy'", "must be one of paper, physical"]),
    ("pam_arm_reference", "profile", "ramp", ["profile = 'ramp'", "must be one of sines, steps"]),
    ("pam_arm_reference", "steps.times", [0.0, -1.0], ["steps.times", "strictly increasing"]),
    ("pam_arm_reference", "sines.amplitude", math.inf, ["sines.amplitude = inf", "finite"]),
]


def test_bad_parameters_at_run_time_refused_with_reason_old_value_kept(
        context, executor, remote_parameters):
    nodes = {n.get_name(): n for n in (ControllerNode(context=context),
                                       PlantNode(context=context),
                                       ReferenceNode(context=context))}
    user = Node("user", context=context)
    for n in (user, *nodes.values()):
        executor.add_node(n)
    remotes = {name: remote_parameters(user, name) for name in nodes}
    before = {name: n.params.config for name, n in nodes.items()}
    names = {name: [s.name for s in specs(type(n.params.config))] for name, n in nodes.items()}
    values = {name: remotes[name].get(names[name]) for name in nodes}

    for node, name, value, words in RUNTIME_CASES:
        (result,) = remotes[node].set({name: value})
        assert not result.successful, (node, name, value)
        for w in words:
            assert w in result.reason, (node, name, value, result.reason)

    # One bad value in an atomic set refuses the good one with it.
    results = remotes["pam_arm_controller"].set({"law": "sta", "sta.gain": -1.0},
                                                atomically=True)
    assert [r.successful for r in results] == [False]
    assert "sta.gain = -1.0" in results[0].reason

    # Old values kept, in the parameters and in what the nodes use.
    for name, n in nodes.items():
        assert remotes[name].get(names[name]) == values[name], name
        assert n.params.config == before[name], name
    assert nodes["pam_arm_controller"].controller.law.name == "csmc"

    # And the same services accept a good value (so the refusals above are not a dead line).
    (ok,) = remotes["pam_arm_controller"].set({"sta.exponent": 0.4})
    assert ok.successful and nodes["pam_arm_controller"].params.config.sta_exponent == 0.4


def _yaml(node: str, values: dict, wildcard: bool = False) -> str:
    lines = [("/**" if wildcard else node) + ":", "  ros__parameters:"]
    lines += [f"    {k}: {v}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


#: (node, YAML values, words of the one line: parameter, value, rule)
STARTUP_CASES = [
    ("pam_arm_controller", {"law": "pid"}, ["law = 'pid'", "must be one of csmc, sta"]),
    ("pam_arm_controller", {"csmc.gain": -1.0}, ["csmc.gain = -1.0", ">= 0"]),
    ("pam_arm_controller", {"sta.integral_gain": -1.0}, ["sta.integral_gain = -1.0", ">= 0"]),
    ("pam_arm_controller", {"sta.exponent": 0.0}, ["sta.exponent = 0.0", "> 0 and <= 0.5"]),
    ("pam_arm_controller", {"sta.exponent": 0.7}, ["sta.exponent", "0.7", "Max: 0.5"]),
    ("pam_arm_controller", {"sta.gain": "fast"}, ["sta.gain", "wrong type", "double"]),
    ("pam_arm_controller", {"law": 3}, ["law", "wrong type", "string"]),
    ("pam_arm_sim", {"dt": 0.0}, ["dt", "0.0", "Min: 1e-06"]),
    ("pam_arm_sim", {"dt": -0.001}, ["dt", "-0.001", "Min: 1e-06"]),
    ("pam_arm_sim", {"dt": "fast"}, ["dt", "wrong type", "double"]),
    ("pam_arm_sim", {"mode": "turbo"}, ["mode = 'turbo'", "must be one of realtime, lockstep"]),
    ("pam_arm_sim", {"command_delay": 0.0015},
     ["command_delay = 0.0015", "whole number of steps of dt = 0.001 s"]),
    ("pam_arm_reference", {"profile": "ramp"}, ["profile = 'ramp'", "sines, steps"]),
]


@pytest.mark.parametrize("wildcard", [False, True], ids=["node_name", "wildcard"])
def test_bad_parameters_in_yaml_end_the_node_with_one_line(tmp_path, capfd, wildcard):
    for i, (node, values, words) in enumerate(STARTUP_CASES):
        path = tmp_path / f"case{i}.yaml"
        path.write_text(_yaml(node, values, wildcard))
        main = importlib.import_module(graph.NODES[node]).main
        code = main(["--ros-args", "--params-file", str(path)])
        out, err = capfd.readouterr()
        lines = [line for line in (out + err).splitlines() if line.strip()]
        assert code == 2, (values, out, err)
        assert len(lines) == 1 and lines[0].startswith("error: "), (values, lines)
        assert f"{node}: parameter" in lines[0], lines[0]
        for w in words:
            assert w in lines[0], (values, lines[0])


def test_integers_are_taken_for_doubles_at_start_up(tmp_path, context):
    path = tmp_path / "ints.yaml"
    path.write_text(_yaml("pam_arm_controller", {"csmc.gain": 2, "surface_slope": 3}, False))
    node = ControllerNode(context=context, cli_args=["--ros-args", "--params-file", str(path)])
    try:
        assert node.params.config.csmc_gain == 2.0 and node.params.config.surface_slope == 3.0
        assert node.get_parameter("csmc.gain").type_ == Parameter.Type.DOUBLE
    finally:
        node.destroy_node()


def one_line_failure(module: str, *ros_args: str) -> str:
    """Run node ``module`` as a process with ``ros_args``; it must exit with 2 and one line
    (no traceback), which is returned."""
    done = subprocess.run([sys.executable, "-m", module, "--ros-args", *ros_args],
                          capture_output=True, text=True, timeout=60)
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert done.returncode == 2, (ros_args, done.stderr)
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


@pytest.mark.subprocess
def test_bad_yaml_as_a_process_exits_non_zero_with_one_line(tmp_path):
    for node, values, words in [STARTUP_CASES[3], STARTUP_CASES[11], STARTUP_CASES[12]]:
        path = tmp_path / f"{node}.yaml"
        path.write_text(_yaml(node, values))
        line = one_line_failure(graph.NODES[node], "--params-file", str(path))
        assert all(w in line for w in words), line


@pytest.mark.subprocess
@pytest.mark.parametrize("node, arg, words", [
    (CONTROLLER_NODE, "sta.exponent:=0.9", "sta.exponent"),
    (CONTROLLER_NODE, "law:=bogus", "law"),
    (CONTROLLER_NODE, "csmc.gain:=abc", "csmc.gain"),
    (PLANT_NODE, "dt:=-0.001", "dt"),
    (REFERENCE_NODE, "steps.times:=[0.0, -1.0]", "steps.times"),
])
def test_bad_start_parameter_exits_with_one_line(node, arg, words):
    assert words in one_line_failure(graph.NODES[node], "-p", arg)


def test_unreadable_params_file_ends_the_node_with_one_line(tmp_path, capfd):
    broken = tmp_path / "broken.yaml"
    broken.write_text("pam_arm_controller:\n  ros__parameters:\n    law: [sta\n")
    for path in (broken, tmp_path / "missing.yaml"):
        try:
            code = controller_main(["--ros-args", "--params-file", str(path)])
        except Exception as exc:  # noqa: BLE001  (an exception escaping main() is the failure)
            pytest.fail(f"{path.name}: {type(exc).__name__} escaped main(): {exc}")
        out, err = capfd.readouterr()
        ours = [line for line in err.splitlines() if line.startswith("error: ")]
        assert code == 2 and len(ours) == 1 and path.name in ours[0]


def test_a_misspelt_parameter_is_named_not_silently_dropped(
        context, executor, make_probe, params, spin_until):
    probe = make_probe()
    executor.add_node(probe)
    assert spin_until(executor, lambda: probe.count_publishers("/rosout") >= 1, timeout=10)
    controller = ControllerNode(context=context, parameter_overrides=params(
        sta__gian=3.0, law="sta"))
    executor.add_node(controller)
    assert spin_until(executor, lambda: probe.said("pam_arm_controller", "ignored unknown",
                                                   "sta.gian"), timeout=10)
    assert controller.params.config.sta_gain == 2.0  # the default: the typo changed nothing


def test_wait_for_takes_node_names_only(context, params):
    with pytest.raises(StartupError, match=r"wait_for = \['probe', ''\]: must be node names"):
        PlantNode(context=context, parameter_overrides=params(wait_for=["probe", ""]))


def test_a_node_refusing_its_start_values_leaves_nothing_behind(
        context, executor, make_probe, params, spin_until):
    """A node that refuses its parameters is gone at once: no stray node in the graph, and
    none that, collected later, would silence the /rosout of the next node of its name."""
    probe = make_probe()
    executor.add_node(probe)
    with pytest.raises(StartupError, match="law"):
        ControllerNode(context=context, parameter_overrides=params(law="pid"))
    controller = ControllerNode(context=context)
    executor.add_node(controller)
    gc.collect()
    controller.get_logger().info("still heard")
    assert spin_until(executor, lambda: probe.said("pam_arm_controller", "still heard"),
                      timeout=10), probe.logs
    assert probe.get_node_names().count("pam_arm_controller") == 1
