"""``pam-arm report`` (any recorded runs, side by side) and ``pam-arm paper`` (the paper
reproduced from its four runs): their arguments and what they run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["report_parser", "paper_parser"]


def cmd_report(args) -> int:
    from pam_arm_analysis.report import ReportError, report

    try:
        out = report([Path(b) for b in args.bags], Path(args.output),
                     namespace=args.namespace, progress=print)
    except ReportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report: {out}")
    return 0


def _studies() -> dict:
    """``--studies`` names → the report's side studies."""
    from pam_arm_analysis.paper.sections import DELAY, MAPS, RIG

    return {"delay": DELAY, "robustness": MAPS, "rig": RIG}


def _chosen(text: str) -> list:
    """The sections ``--studies`` names: a comma list of delay, robustness, rig; all; none."""
    studies = _studies()
    if text == "all":
        return list(studies.values())
    names = [] if text == "none" else [n.strip() for n in text.split(",")]
    unknown = [n for n in names if n not in studies]
    if unknown:
        raise ValueError(f"--studies {text}: unknown {', '.join(unknown)}; choose from "
                         f"{', '.join(studies)}, all or none")
    return [studies[n] for n in names]


def cmd_paper(args) -> int:
    from pam_arm_analysis.loop.runs import NotARunError, read_run
    from pam_arm_analysis.paper.report import reproduce
    from pam_arm_analysis.paper.study import NAMES
    from pam_arm_bag import BagError

    try:
        sections = _chosen(args.studies)
        names = [Path(b).name for b in args.bags]
        strangers = [n for n in names if n not in NAMES]
        if strangers:
            raise ValueError(f"{', '.join(strangers)}: the paper's runs are named "
                             f"{', '.join(NAMES)} (pam-arm report measures any run)")
        runs = {name: read_run(Path(b)) for name, b in zip(names, args.bags)}
    except (BagError, NotARunError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    counts = {} if args.monte_carlo is None else {"monte_carlo_runs": args.monte_carlo}
    out = reproduce(Path(args.output), runs=runs, progress=print, sections=sections, **counts)
    print(f"paper: {out}")
    return 0


def report_parser(sub: argparse._SubParsersAction) -> None:
    """``pam-arm report``, on ``sub``."""
    p = sub.add_parser("report", help="any recorded runs: metrics, figures, side by side")
    p.add_argument("bags", nargs="+", metavar="BAG",
                   help="bag folders (or .mcap files) of pam-arm runs; ratios are to the first")
    p.add_argument("--output", "-o", default="report",
                   help="report folder: new, or an earlier report's (default: report)")
    p.add_argument("--namespace", help="the arm's namespace, for bags of several arms (/arm2)")
    p.set_defaults(func=cmd_report)


def paper_parser(sub: argparse._SubParsersAction) -> None:
    """``pam-arm paper``, on ``sub``."""
    p = sub.add_parser("paper", help="the paper reproduced from its four runs: claims, "
                                     "Figs. 4-24, the studies")
    p.add_argument("bags", nargs="*", metavar="BAG",
                   help="bags named csmc_sines, sta_sines, csmc_steps, sta_steps; the runs "
                        "not given are simulated (make demo records all four first)")
    p.add_argument("--output", "-o", default="paper", help="report folder (default: paper)")
    p.add_argument("--studies", default="none", metavar="LIST",
                   help="side studies to add: a comma list of delay, robustness (needs the "
                        "sweep extra), rig; or all (what make demo writes); default none")
    p.add_argument("--monte-carlo", type=int, metavar="N",
                   help="Monte Carlo runs per law (default: the report's; 0 skips it)")
    p.set_defaults(func=cmd_paper)
