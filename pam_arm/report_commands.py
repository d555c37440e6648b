"""``pam-arm report`` (any recorded runs, side by side) and ``pam-arm paper`` (the paper
reproduced from its four runs): their arguments and what they run."""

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


def cmd_paper(args) -> int:
    from pam_arm_analysis.loop.runs import NotARunError, read_run
    from pam_arm_analysis.paper.report import reproduce
    from pam_arm_bag import BagError

    try:
        runs = {Path(b).name: read_run(Path(b)) for b in args.bags}
        out = reproduce(Path(args.output), runs=runs, progress=print)
    except (BagError, NotARunError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report: {out}")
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
    p.add_argument("bags", nargs="+", metavar="BAG",
                   help="bags named csmc_sines, sta_sines, csmc_steps, sta_steps (the runs "
                        "not given are simulated)")
    p.add_argument("--output", "-o", default="paper", help="report folder (default: paper)")
    p.set_defaults(func=cmd_paper)
