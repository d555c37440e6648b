"""``pam-arm``: the umbrella command.

pam-arm run      the whole graph, in one process or as processes
pam-arm param    list/get/set/describe/dump a running node's parameters (like ``ros2 param``)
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
import os
import sys
from pathlib import Path

from pam_arm.commands import (
    cmd_bag,
    cmd_demo,
    cmd_lifecycle,
    cmd_param,
    cmd_params,
    cmd_replay,
    cmd_run,
    cmd_simulate,
    cmd_status,
)
from pam_arm.node_parameters import UsageError
from pam_arm.report_commands import paper_parser, report_parser
from pam_arm_common.names import LAWS, MODES, PROFILES
from pam_arm_common.usage import Parser

__all__ = ["main", "parser"]


def _sweep_error(exc, spec: str) -> int:
    """One ``error:`` line for an error of a sweep or a tuning: 2 for a mistake in what was
    given (the spec, an option, the output folder), 1 for what is missing around it (a
    scheduler that does not answer, an extra not installed).
    """
    from pam_arm_analysis.sweeps.errors import ExtraMissing, SchedulerError, SpecError

    print(f"error: {spec}: {exc}" if isinstance(exc, SpecError) else f"error: {exc}",
          file=sys.stderr)
    return 1 if isinstance(exc, (SchedulerError, ExtraMissing)) else 2


def cmd_sweep(args) -> int:
    from pam_arm_analysis.sweeps.errors import SweepError
    from pam_arm_analysis.sweeps.sweep import sweep
    from pam_arm_analysis.sweeps.sweep_spec import load

    maps = args.map or []
    try:
        spec = load(Path(args.spec))
        if maps:
            from pam_arm_analysis.sweeps.sweep_map import check_map

            for x, y, metric in maps:  # refused before anything runs, as the spec
                check_map(spec, x, y, metric)
        table = sweep(spec, Path(args.output), workers=args.workers, chunk_size=args.chunk_size,
                      scheduler=args.scheduler, dask_local=args.dask_local)
    except SweepError as exc:
        return _sweep_error(exc, args.spec)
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
    from pam_arm_analysis.sweeps.errors import SweepError
    from pam_arm_analysis.sweeps.tune import tune
    from pam_arm_analysis.sweeps.tune_output import REPORT, summary
    from pam_arm_analysis.sweeps.tune_spec import load

    try:
        spec = load(Path(args.spec))
        result = tune(spec, Path(args.output), workers=args.workers, scheduler=args.scheduler,
                      dask_local=args.dask_local)
    except SweepError as exc:
        return _sweep_error(exc, args.spec)
    except KeyboardInterrupt:
        kept = (Path(args.output) / REPORT).exists()
        print("interrupted: " + (f"the candidates evaluated so far and the best of them are in "
                                 f"{args.output} (a tuning does not resume)" if kept else
                                 "before the optimizer started: nothing written"),
              file=sys.stderr)
        return 130
    print(summary(result, Path(args.output)))
    return 0


def _engine_options(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="local processes (default: the CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on this Dask scheduler, e.g. tcp://10.0.0.5:8786")
    where.add_argument("--dask-local", type=int, metavar="N",
                       help="run on a Dask LocalCluster of N workers")


def _graph_options(p: argparse.ArgumentParser, offline: bool = False) -> None:
    p.add_argument("--law", choices=LAWS, help="controller law")
    p.add_argument("--reference", choices=PROFILES, help="reference profile")
    if offline:
        p.add_argument("--duration", type=float, help="sim time to run [s] (default: the "
                       "paper's for the profile, 100 s of sines or 60 s of steps)")
    else:
        p.add_argument("--duration", type=float, help="sim time to run [s]; 0 = run on")
        p.add_argument("--mode", choices=MODES,
                       help="the plant's time mode (the other nodes follow it)")
    p.add_argument("--set", "-s", action="append", metavar="NODE:NAME=VALUE",
                   help="any parameter, e.g. pam_arm_controller:sta.gain=3.0 (repeatable)")


def _run_parser(sub) -> None:
    p = sub.add_parser("run", help="run the graph (plant, reference, controller)")
    _graph_options(p)
    p.add_argument("--processes", action="store_true",
                   help="one process per node over DDS (default: all in this process)")
    p.add_argument("--record", metavar="BAG", help="also record the run into this bag folder")
    p.add_argument("--params-file", type=Path, help="a ROS parameters YAML file for the nodes "
                   "(the options above win over it)")
    p.add_argument("--namespace", help="run the graph in this namespace, e.g. /arm2")
    p.add_argument("--live", action="store_true",
                   help="also start the Foxglove bridge (ws://127.0.0.1:8765; set "
                        "pam_arm_bridge:port=... to change)")
    p.set_defaults(func=cmd_run)


def _status_parser(sub) -> None:
    p = sub.add_parser("status", help="every node's /diagnostics, once")
    p.add_argument("--listen", type=float, default=10.0, help="wait at most this long [s] "
                   "for every node publishing /diagnostics to be heard (default 10)")
    p.set_defaults(func=cmd_status)


def _client_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("node", help="node name, e.g. pam_arm_controller or /arm2/pam_arm_controller")


def _param_parser(sub) -> None:
    p = sub.add_parser("param", help="list, get, set, describe or dump a running node's "
                                     "parameters")
    p.add_argument("action", choices=("list", "get", "set", "describe", "dump"))
    _client_options(p)
    p.add_argument("name", nargs="?", help="parameter name")
    p.add_argument("value", nargs="?", help="value to set, as YAML (2.0, sta, [0.1, 0.2])")
    p.add_argument("--timeout", type=float, default=5.0, help="wait for the node this long [s]")
    p.set_defaults(func=cmd_param)


def _lifecycle_parser(sub) -> None:
    p = sub.add_parser("lifecycle", help="get, list or change a managed node's lifecycle state")
    p.add_argument("action", choices=("get", "list", "set"))
    _client_options(p)
    p.add_argument("transition", nargs="?",
                   help="for set: configure, activate, deactivate, cleanup or shutdown")
    p.add_argument("--timeout", type=float, default=5.0, help="wait for the node this long [s]")
    p.set_defaults(func=cmd_lifecycle)


def _simulate_parser(sub) -> None:
    p = sub.add_parser("simulate", help="one run offline (no ROS), metrics as JSON")
    _graph_options(p, offline=True)
    p.set_defaults(func=cmd_simulate)


def _demo_parser(sub) -> None:
    p = sub.add_parser("demo", help="the paper's four runs through the graph, bags and report")
    p.add_argument("--output", default="bags", help="folder for the bags and the report")
    p.add_argument("--processes", action="store_true", help="run the nodes as processes")
    p.set_defaults(func=cmd_demo)


def _params_parser(sub) -> None:
    p = sub.add_parser("params", help="path of a ready-made parameter file of the paper's runs")
    p.add_argument("name", nargs="?", help="csmc_sines, sta_sines, csmc_steps or sta_steps")
    p.set_defaults(func=cmd_params)


def _bag_parser(sub) -> None:
    p = sub.add_parser("bag", help="inspect or repair a bag")
    p.add_argument("action", choices=("info", "reindex"))
    p.add_argument("path", help="bag folder or .mcap file")
    p.set_defaults(func=cmd_bag)


def _replay_parser(sub) -> None:
    p = sub.add_parser("replay", help="a bag onto the graph, or with --live to Foxglove (play, "
                       "pause, seek and speed from its playback bar)")
    p.add_argument("--live", action="store_true", help="serve the bag to Foxglove instead "
                   "(pam-arm replay --live BAG --help for its options)")
    p.add_argument("options", nargs=argparse.REMAINDER,
                   help="BAG and the options of pam-arm-replay (or of --live)")
    p.set_defaults(func=cmd_replay)


def _sweep_parser(sub) -> None:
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


def _tune_parser(sub) -> None:
    p = sub.add_parser("tune", help="tune the controller's gains over Monte Carlo draws "
                                    "(differential evolution on processes or Dask)")
    p.add_argument("spec", help="tune spec (YAML): scenario, base, tune (bounds), draws, "
                                "cost, optimizer")
    p.add_argument("--output", "-o", required=True,
                   help="new folder for evaluations.parquet, pareto.png/.csv, tuned.yaml, "
                        "tune.md")
    _engine_options(p)
    p.set_defaults(func=cmd_tune)


#: The subcommands, in the order of ``pam-arm --help``.
SUBCOMMANDS = (_run_parser, _status_parser, _param_parser, _lifecycle_parser, _simulate_parser,
               _demo_parser, report_parser, paper_parser, _params_parser, _bag_parser,
               _replay_parser, _sweep_parser, _tune_parser)


def parser() -> argparse.ArgumentParser:
    """The ``pam-arm`` command line: one subcommand for each of :data:`SUBCOMMANDS`."""
    top = Parser(prog="pam-arm", description=__doc__,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = top.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return top


def _mistake(exc: BaseException) -> str | None:
    """The one line of a mistake in what was typed (None for anything else)."""
    from pam_arm_bag import BagError

    if isinstance(exc, (UsageError, BagError)):
        return str(exc)
    return None


def main(argv: list[str] | None = None) -> int:
    """Run ``pam-arm``; a mistake in what was typed is one ``error:`` line and exit code 2."""
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # the reader went away (| head): stop quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except Exception as exc:
        line = _mistake(exc)
        if line is None:
            raise
        print(f"error: {line}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
