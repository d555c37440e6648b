"""``pam-arm report BAG [BAG ...] --output DIR``: exactly the runs it is given, measured,
side by side, drawn. No ROS here but the bag reader's message classes.

Every bag is read before anything is written, so a missing, damaged or foreign bag stops the
report with one line naming it and leaves no folder behind.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from pam_arm_analysis.formatting import Progress, quiet
from pam_arm_analysis.loop.runs import NotARunError, read_run
from pam_arm_analysis.loop.simulate import Run
from pam_arm_analysis.report.figures import figures
from pam_arm_analysis.report.measures import METRICS, RunMeasures, measure
from pam_arm_analysis.report.text import best, markdown
from pam_arm_bag import BagError

__all__ = ["report", "ReportError", "run_names"]

#: The files a report folder holds besides its figures: a folder with them may be rewritten.
MARKDOWN, METRICS_JSON = "report.md", "metrics.json"


class ReportError(Exception):
    """A report that cannot be made; the message is one line for the user."""


def run_names(bags: list[Path]) -> list[str]:
    """A name per bag for tables and legends: its folder's name, with as many parent folders
    as it takes to tell two of the same name apart.
    """
    paths = [Path(os.path.abspath(b)) for b in bags]
    if len(set(paths)) < len(paths):
        twice = next(str(b) for b, p in zip(bags, paths) if paths.count(p) > 1)
        raise ReportError(f"{twice} is given twice")
    depth = 1
    while True:
        names = ["/".join(p.with_suffix("").parts[-depth:]) if p.suffix == ".mcap"
                 else "/".join(p.parts[-depth:]) for p in paths]
        if len(set(names)) == len(names):
            return names
        depth += 1


def _check_output(output: Path) -> None:
    if output.exists() and not output.is_dir():
        raise ReportError(f"{output} exists and is not a folder")
    if output.is_dir() and any(output.iterdir()) and not (output / METRICS_JSON).exists():
        raise ReportError(f"{output} holds other files: give a new folder or an earlier "
                          f"report's")


def _read(bags: list[Path], names: list[str], namespace: str | None,
          progress: Progress) -> list[tuple[str, Run]]:
    runs = []
    for bag, name in zip(bags, names):
        start = time.monotonic()
        try:
            run = read_run(bag, namespace)
        except (BagError, NotARunError) as exc:
            raise ReportError(str(exc).replace("\n", " ")) from None
        progress(f"report: {name}: {len(run.t)} steps read in {time.monotonic() - start:.1f} s")
        runs.append((name, run))
    return runs


def report(bags: list[Path], output: Path, namespace: str | None = None,
           progress: Progress = quiet, draw: bool = True) -> Path:
    """Measure and draw the runs recorded in ``bags``; returns ``output/report.md``.

    Parameters
    ----------
    bags : list of path
        Bag folders (or ``.mcap`` files) of pam-arm runs, in the order of the table's columns:
        ratios are to the first.
    output : path
        The report's folder: created, or an earlier report's, rewritten.
    namespace : str, optional
        The arm's namespace, for bags that hold several arms.
    progress : callable
        Takes a line per stage (e.g. ``print``).
    draw : bool
        Write the figures (PNG).

    Raises
    ------
    ReportError
        A bag that cannot be read or holds no pam-arm run, or an output that is not a folder
        for a report; nothing is written then.
    """
    if not bags:
        raise ReportError("no bag given")
    bags = [Path(b) for b in bags]
    _check_output(output)
    runs = _read(bags, run_names(bags), namespace, progress)
    try:
        measured = [(measure(name, run, str(bag)), run) for (name, run), bag in zip(runs, bags)]
    except ValueError as exc:
        raise ReportError(str(exc)) from None
    output.mkdir(parents=True, exist_ok=True)
    pictures = []
    if draw:
        start = time.monotonic()
        pictures = figures(measured, output)
        progress(f"report: {len(pictures)} figures in {time.monotonic() - start:.1f} s")
    only = [m for m, _ in measured]
    (output / METRICS_JSON).write_text(json.dumps(_document(only), indent=2, allow_nan=False)
                                       + "\n")
    path = output / MARKDOWN
    path.write_text(markdown(only, pictures))
    return path


def _document(runs: list[RunMeasures]) -> dict:
    return {"runs": [m.to_dict() for m in runs],
            "best": {key: best(runs, key) for key in METRICS} if len(runs) > 1 else {}}
