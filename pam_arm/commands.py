"""What the subcommands of ``pam-arm`` do: ``run``, ``param``, ``lifecycle``, ``simulate``,
``demo``, ``report``, ``status``, ``params``, ``bag`` and ``replay`` (the parser and ``main``
are :mod:`pam_arm.cli`'s, with ``sweep`` and ``tune``).

Each takes the parsed arguments and returns the exit code. A mistake in what was typed
raises :class:`pam_arm.node_parameters.UsageError` (or a bag's :class:`pam_arm_bag.BagError`),
which ``main`` prints as one ``error:`` line with exit code 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from pam_arm.node_parameters import (
    UsageError,
    check_names,
    check_namespace,
    check_nodes,
    node_values,
    warn_unknown_sections,
)
from pam_arm_common.names import (
    BRIDGE_NODE,
    CONTROLLER_NODE,
    LOOP_NODES,
    PLANT_NODE,
    RECORDER_NODE,
    REFERENCE_NODE,
)

__all__ = ["cmd_run", "cmd_param", "cmd_lifecycle", "cmd_simulate", "cmd_demo",
           "cmd_status", "cmd_params", "cmd_bag", "cmd_replay"]


def _run_parameters(args) -> dict[str, dict]:
    """Per-node parameters from the options given (only those: a params file fills the rest)."""
    params = node_values(args.set or [])
    plant = params.setdefault(PLANT_NODE, {})
    controller = params.setdefault(CONTROLLER_NODE, {})
    if getattr(args, "mode", None):
        plant["mode"] = args.mode
    if args.duration is not None:
        plant["duration"] = args.duration
    if args.law:
        controller["law"] = args.law
    if args.reference:
        params.setdefault(REFERENCE_NODE, {})["profile"] = args.reference
    return params


def _graph_nodes(args) -> list[str]:
    """The nodes ``pam-arm run`` starts with these options."""
    return (([RECORDER_NODE] if args.record else []) + ([BRIDGE_NODE] if args.live else [])
            + list(LOOP_NODES))


def _checked_run_parameters(args) -> dict[str, dict]:
    """:func:`_run_parameters`, every node and parameter named checked against the graph."""
    from pam_arm_analysis.loop.scenarios import NODE_CONFIGS
    from pam_arm_live.config import BridgeConfig

    params = _run_parameters(args)
    nodes = _graph_nodes(args)
    for node, option in ((RECORDER_NODE, "--record BAG"), (BRIDGE_NODE, "--live")):
        if params.get(node) and node not in nodes:
            raise UsageError(f"--set {node}:...: {node} runs only with {option}")
    check_nodes({n: v for n, v in params.items() if v}, nodes)
    check_names(params, {**NODE_CONFIGS, BRIDGE_NODE: BridgeConfig})
    check_namespace(args.namespace)
    warn_unknown_sections(args.params_file, nodes)
    return params


def cmd_run(args) -> int:
    """``pam-arm run``: the loop's nodes, in this process or one process each."""
    params = _checked_run_parameters(args)
    from pam_arm import graph

    record = Path(args.record) if args.record else None
    if record is not None and record.exists():  # the recorder would refuse it: before anything
        raise UsageError(f"--record {record}: already exists; a bag is never written over, "
                         "choose another folder")
    if args.processes:
        cmds = graph.commands(params, args.namespace, record, args.params_file, args.live)
        return graph.run_processes(cmds)
    from pam_arm_common.ros.process import run

    ros_args = ["--ros-args", "--params-file", str(args.params_file)] if args.params_file else None
    return run(lambda context: graph.build(context, params, args.namespace, record, args.live),
               ros_args)


def cmd_param(args) -> int:
    """``pam-arm param``: get, set or list a running node's parameters."""
    from pam_arm.param_client import param_command

    return param_command(args.action, args.node, args.name, args.value, args.timeout)


def cmd_lifecycle(args) -> int:
    """``pam-arm lifecycle``: a managed node's state and transitions."""
    from pam_arm.lifecycle_client import lifecycle_command

    return lifecycle_command(args.action, args.node, args.transition, args.timeout)


def _strict(value):
    """``value`` with every NaN or infinity as None: JSON has no NaN (``null`` it is)."""
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _offline_scenario(args):
    """The scenario of ``pam-arm simulate``: the paper's duration of the profile unless
    ``--duration`` says otherwise; UsageError for a node or value the loop refuses.
    """
    from pam_arm_analysis.loop.scenarios import NODE_CONFIGS, Scenario

    params = _run_parameters(args)
    check_nodes({n: v for n, v in params.items() if v}, LOOP_NODES)
    check_names(params, NODE_CONFIGS)
    try:
        scenario = Scenario().with_parameters(params.get(PLANT_NODE), params.get(REFERENCE_NODE),
                                              params.get(CONTROLLER_NODE))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.duration is None and "duration" not in params[PLANT_NODE]:
        paper = Scenario.paper(scenario.controller.law, scenario.reference.profile)
        scenario = scenario.with_parameters({"duration": paper.plant.duration})
    if scenario.plant.duration == 0.0:
        raise UsageError("duration = 0.0: an offline run needs a duration > 0 [s]")
    return scenario


def cmd_simulate(args) -> int:
    """``pam-arm simulate``: one offline closed loop, its metrics printed as JSON."""
    from pam_arm_analysis.loop import metrics
    from pam_arm_analysis.loop.simulate import simulate

    scenario = _offline_scenario(args)
    result = metrics.compute(simulate(scenario)).to_dict()
    if result["settle"] >= scenario.plant.duration:  # the sweep's rule: no e to measure
        raise UsageError(f"settle = {result['settle']!r}: must be less than the duration, "
                         f"{scenario.plant.duration!r} s: no sample to measure e on")
    print(json.dumps(_strict(result), indent=2, allow_nan=False))
    return 0


def cmd_demo(args) -> int:
    """``pam-arm demo``: the demo's runs recorded into ``--output``."""
    from pam_arm.demo import demo

    return demo(Path(args.output), processes=args.processes)


def cmd_status(args) -> int:
    """``pam-arm status``: the nodes' ``/diagnostics``, heard for ``--listen`` seconds."""
    from pam_arm.status import status_command

    return status_command(args.listen)


def cmd_params(args) -> int:
    """``pam-arm params``: the path of a scenario's parameters file, or of them all."""
    from pam_arm import scenario_files

    if args.name is None:
        print("\n".join(str(scenario_files.path(n)) for n in scenario_files.NAMES))
        return 0
    try:
        print(scenario_files.path(args.name))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return 0


def cmd_bag(args) -> int:
    """``pam-arm bag info|reindex``: a bag's summary (exit 1 if damaged), or its repair."""
    from pam_arm_bag import BagReader, info, reindex

    if args.action == "info":
        with BagReader(Path(args.path)) as reader:
            damaged = reader.damaged_chunks()
        print(info(Path(args.path), damaged))
        return 1 if damaged else 0  # a damaged chunk is said in the text, and by the code
    print(reindex(Path(args.path)))
    return 0


def cmd_replay(args) -> int:
    """``pam-arm replay``: a bag played back on its topics, or served to Foxglove (``--live``)."""
    if args.live:  # no graph: a Foxglove server with a playback bar
        from pam_arm_live.replay import main as serve

        return serve(args.options)
    from pam_arm_bag.replay import main as replay

    return replay(args.options)
