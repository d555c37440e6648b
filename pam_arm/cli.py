"""``pam-arm``: the umbrella command.

    pam-arm run      the whole graph, in one process or as processes
    pam-arm param    list/get/set/describe a running node's parameters (like ``ros2 param``)
    pam-arm lifecycle get/list/set a managed node's lifecycle state (like ``ros2 lifecycle``)
    pam-arm status   every node's /diagnostics, once
    pam-arm simulate the closed loop offline, no ROS: metrics of one run
    pam-arm demo     the paper's four runs through the graph, recorded, and the report
    pam-arm report   any recorded runs measured and drawn, side by side
    pam-arm paper    the paper reproduced from its four runs (claims, figures, studies)
    pam-arm params   the path of a ready-made parameter file (the paper's runs)
    pam-arm bag      info / reindex a bag
    pam-arm replay   a bag onto the graph (pam-arm-replay); with --live, to Foxglove
    pam-arm sweep    many offline runs over a grid of parameters, on processes or Dask
    pam-arm tune     tune the controller's gains over Monte Carlo draws (differential evolution)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from pam_arm import report_commands
from pam_arm_common.names import CONTROLLER_NODE, LAWS, MODES, PLANT_NODE, PROFILES, REFERENCE_NODE

__all__ = ["main"]


def _node_values(pairs: list[str]) -> dict[str, dict]:
    """``NODE:NAME=VALUE`` strings → {node: {name: value}} (values parsed as YAML)."""
    out: dict[str, dict] = {}
    for pair in pairs:
        node, sep, rest = pair.partition(":")
        name, eq, value = rest.partition("=")
        if not (sep and eq and node and name):
            raise SystemExit(f"error: --set {pair!r}: write NODE:NAME=VALUE, "
                             "e.g. pam_arm_controller:sta.gain=3.0")
        out.setdefault(node, {})[name] = yaml.safe_load(value)
    return out


def _run_parameters(args) -> dict[str, dict]:
    """Per-node parameters from the options given (only those: a params file fills the rest)."""
    params = _node_values(args.set or [])
    plant = params.setdefault(PLANT_NODE, {})
    controller = params.setdefault(CONTROLLER_NODE, {})
    if args.mode:
        plant["mode"] = args.mode
    if args.duration is not None:
        plant["duration"] = args.duration
    if args.law:
        controller["law"] = args.law
    if args.reference:
        params.setdefault(REFERENCE_NODE, {})["profile"] = args.reference
    return params


def cmd_run(args) -> int:
    from pam_arm import graph

    params = _run_parameters(args)
    record = Path(args.record) if args.record else None
    if args.processes:
        cmds = graph.commands(params, args.namespace, record, args.params_file, args.live)
        return graph.run_processes(cmds)
    from pam_arm_common.ros import run

    ros_args = ["--ros-args", "--params-file", str(args.params_file)] if args.params_file else None
    return run(lambda context: graph.build(context, params, args.namespace, record, args.live),
               ros_args)


def cmd_param(args) -> int:
    from pam_arm.param_client import param_command

    return param_command(args.action, args.node, args.name, args.value, args.timeout)


def cmd_lifecycle(args) -> int:
    from pam_arm.lifecycle_client import lifecycle_command

    return lifecycle_command(args.action, args.node, args.transition, args.timeout)


def cmd_simulate(args) -> int:
    from pam_arm_analysis.loop import metrics
    from pam_arm_analysis.loop.simulate import Scenario, simulate

    params = _run_parameters(args)
    scenario = Scenario().with_parameters(params.get(PLANT_NODE), params.get(REFERENCE_NODE),
                                          params.get(CONTROLLER_NODE))
    if scenario.plant.duration == 0:
        scenario = scenario.with_parameters({"duration": 100.0 if scenario.reference.profile == "sines" else 60.0})
    run = simulate(scenario)
    print(json.dumps(metrics.compute(run).to_dict(), indent=2))
    return 0


def cmd_demo(args) -> int:
    from pam_arm.demo import demo

    return demo(Path(args.output), processes=args.processes)


def cmd_status(args) -> int:
    from pam_arm.status import status_command

    return status_command(args.listen)


def cmd_params(args) -> int:
    from pam_arm import scenario_files

    if args.name is None:
        print("\n".join(str(scenario_files.path(n)) for n in scenario_files.NAMES))
        return 0
    try:
        print(scenario_files.path(args.name))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def cmd_bag(args) -> int:
    from pam_arm_bag import BagError, BagReader, info, reindex

    try:
        if args.action == "info":
            with BagReader(Path(args.path)) as reader:
                damaged = reader.damaged_chunks()
            print(info(Path(args.path), damaged))
            return 1 if damaged else 0
        else:
            print(reindex(Path(args.path)))
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


def cmd_replay(args) -> int:
    if args.live:  # no graph: a Foxglove server with a playback bar
        from pam_arm_live.replay import main as serve

        return serve(args.options)
    from pam_arm_bag.replay import main as replay

    return replay(args.options)


def cmd_sweep(args) -> int:
    from pam_arm_analysis.sweeps.sweep import OutputError, sweep
    from pam_arm_analysis.sweeps.sweep_spec import SpecError, load

    maps = args.map or []
    try:
        spec = load(Path(args.spec))
        if maps:
            from pam_arm_analysis.sweeps.sweep_map import check_map

            for x, y, metric in maps:  # refused before anything runs, as the spec
                check_map(spec, x, y, metric)
        table = sweep(spec, Path(args.output), workers=args.workers, chunk_size=args.chunk_size,
                      scheduler=args.scheduler, dask_local=args.dask_local)
    except (SpecError, OutputError) as exc:
        print(f"error: {args.spec if isinstance(exc, SpecError) else args.output}: {exc}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted: the chunks written are kept in {args.output}; run the same "
              "command again to resume", file=sys.stderr)
        return 130
    print(f"{spec.runs} runs ({spec.points} points x {spec.runs_per_point}): {table}")
    if maps:
        import pyarrow.parquet as pq

        from pam_arm_analysis.sweeps.sweep_map import compute_map, write_map

        rows = pq.read_table(table).to_pydict()
        for x, y, metric in maps:
            png, csv_path = write_map(compute_map(spec, rows, x, y, metric),
                                      Path(args.output) / "maps")
            print(f"map: {png} {csv_path}")
    return 0


def cmd_tune(args) -> int:
    from pam_arm_analysis.sweeps.sweep import OutputError
    from pam_arm_analysis.sweeps.tune import tune
    from pam_arm_analysis.sweeps.tune_spec import SpecError, load

    try:
        spec = load(Path(args.spec))
        result = tune(spec, Path(args.output), workers=args.workers, scheduler=args.scheduler,
                      dask_local=args.dask_local)
    except SpecError as exc:
        print(f"error: {args.spec}: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: nothing written (a tuning does not resume)", file=sys.stderr)
        return 130
    best, paper = result.best, result.paper
    gains = ", ".join(f"{key.partition(':')[2]} = {best[key]:.6g}" for key in spec.keys)
    print(f"{len(result.rows) - 1} candidates: {gains}; cost {best['cost']:.6g} (the paper's "
          f"gains {paper['cost']:.6g}); {Path(args.output) / 'tune.md'}")
    return 0


def _engine_options(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="local processes (default: the CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on this Dask scheduler, e.g. tcp://10.0.0.5:8786")
    where.add_argument("--dask-local", type=int, metavar="N",
                       help="run on a Dask LocalCluster of N workers")


def _graph_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--law", choices=LAWS, help="controller law")
    p.add_argument("--reference", choices=PROFILES, help="reference profile")
    p.add_argument("--duration", type=float, help="sim time to run [s]; 0 = run on")
    p.add_argument("--mode", choices=MODES, help="the plant's time mode (the other nodes follow it)")
    p.add_argument("--set", "-s", action="append", metavar="NODE:NAME=VALUE",
                   help="any parameter, e.g. pam_arm_controller:sta.gain=3.0 (repeatable)")


def _replay_parser(sub) -> None:
    p = sub.add_parser("replay", help="a bag onto the graph, or with --live to Foxglove (play, "
                       "pause, seek and speed from its playback bar)")
    p.add_argument("--live", action="store_true", help="serve the bag to Foxglove instead "
                   "(pam-arm replay --live BAG --help for its options)")
    p.add_argument("options", nargs=argparse.REMAINDER,
                   help="BAG and the options of pam-arm-replay (or of --live)")
    p.set_defaults(func=cmd_replay)


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="pam-arm", description=__doc__,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = top.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run the graph (plant, reference, controller)")
    _graph_options(p)
    p.add_argument("--processes", action="store_true",
                   help="one process per node over DDS (default: all in this process)")
    p.add_argument("--record", metavar="BAG", help="also record the run into this bag folder")
    p.add_argument("--params-file", type=Path, help="a ROS parameters YAML file for the nodes")
    p.add_argument("--namespace", help="run the graph in this namespace, e.g. /arm2")
    p.add_argument("--live", action="store_true",
                   help="also start the Foxglove bridge (ws://127.0.0.1:8765; set "
                        "pam_arm_bridge:port=... to change)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("status", help="every node's /diagnostics, once")
    p.add_argument("--listen", type=float, default=2.5, help="listen this long [s]")
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("param", help="list, get, set or describe a running node's parameters")
    p.add_argument("action", choices=("list", "get", "set", "describe", "dump"))
    p.add_argument("node", help="node name, e.g. pam_arm_controller or /arm2/pam_arm_controller")
    p.add_argument("name", nargs="?", help="parameter name")
    p.add_argument("value", nargs="?", help="value to set, as YAML (2.0, sta, [0.1, 0.2])")
    p.add_argument("--timeout", type=float, default=5.0, help="wait for the node this long [s]")
    p.set_defaults(func=cmd_param)

    p = sub.add_parser("lifecycle", help="get, list or change a managed node's lifecycle state")
    p.add_argument("action", choices=("get", "list", "set"))
    p.add_argument("node", help="node name, e.g. pam_arm_controller or /arm2/pam_arm_controller")
    p.add_argument("transition", nargs="?",
                   help="for set: configure, activate, deactivate, cleanup or shutdown")
    p.add_argument("--timeout", type=float, default=5.0, help="wait for the node this long [s]")
    p.set_defaults(func=cmd_lifecycle)

    p = sub.add_parser("simulate", help="one run offline (no ROS), metrics as JSON")
    _graph_options(p)
    p.set_defaults(func=cmd_simulate, mode=None)

    p = sub.add_parser("demo", help="the paper's four runs through the graph, bags and report")
    p.add_argument("--output", default="bags", help="folder for the bags and the report")
    p.add_argument("--processes", action="store_true", help="run the nodes as processes")
    p.set_defaults(func=cmd_demo)

    report_commands.add_parsers(sub)

    p = sub.add_parser("params", help="path of a ready-made parameter file of the paper's runs")
    p.add_argument("name", nargs="?", help="csmc_sines, sta_sines, csmc_steps or sta_steps")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("bag", help="inspect or repair a bag")
    p.add_argument("action", choices=("info", "reindex"))
    p.add_argument("path", help="bag folder or .mcap file")
    p.set_defaults(func=cmd_bag)

    _replay_parser(sub)
    p = sub.add_parser("sweep", help="offline runs over a grid of parameters (processes or Dask)")
    p.add_argument("spec", help="sweep spec (YAML): scenario, base, grid, draws, spread, seed")
    p.add_argument("--output", "-o", required=True,
                   help="folder for runs.parquet, manifest.yaml and the chunks; rerun to resume")
    _engine_options(p)
    p.add_argument("--chunk-size", type=int, metavar="K",
                   help="runs per chunk, each written once done (default 256)")
    p.add_argument("--map", nargs=3, action="append", metavar=("X", "Y", "METRIC"),
                   help="also draw METRIC over grid keys X and Y: median and worst run of each "
                        "cell, DIR/maps/*.png and *.csv (repeatable)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("tune", help="tune the controller's gains over Monte Carlo draws "
                                    "(differential evolution on processes or Dask)")
    p.add_argument("spec", help="tune spec (YAML): scenario, base, tune (bounds), draws, "
                                "cost, optimizer")
    p.add_argument("--output", "-o", required=True,
                   help="new folder for evaluations.parquet, pareto.png/.csv, tuned.yaml, "
                        "tune.md")
    _engine_options(p)
    p.set_defaults(func=cmd_tune)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
