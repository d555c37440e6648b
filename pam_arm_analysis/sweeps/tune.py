"""Robust gain tuning (``pam-arm tune``): SciPy's differential evolution over controller
gains, every candidate scored on the same Monte Carlo draws. No ROS here.

A candidate is one point of a sweep: its draws go through
:func:`~pam_arm_analysis.sweeps.sweep.run_chunk` as one vectorised batch (the very runs a sweep of
those gains would make, draw for draw), and the optimizer's population is one round of tasks
of an :class:`~pam_arm_analysis.sweeps.engine.Engine` per generation (``workers=`` of
``differential_evolution``, ``updating='deferred'``), on local processes or Dask. A
candidate's numbers depend on its gains and the spec only, and the optimizer's own draws on
the seed, so the same spec gives the same evaluations and the same gains whatever the
workers.

The paper's gains (the schema's defaults) are evaluated too, on the same draws, to compare
with (the table's first row); when they lie within the bounds they are also one member of the first population
(``x0``), so the tuned cost is never above theirs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from pam_arm_analysis.sweeps.engine import Engine, progress_reporter
from pam_arm_analysis.sweeps.sweep import OutputError, metric_names, package_versions, run_chunk
from pam_arm_analysis.sweeps.tune_spec import TuneSpec

__all__ = ["Objective", "TuneResult", "tune", "score", "STATS", "PAPER_GENERATION"]

#: Each metric of a candidate is kept as these two statistics over its draws.
STATS = ("mean", "worst")
#: ``generation`` of the paper's gains in the table (the optimizer's first population is 0).
PAPER_GENERATION = -1


def score(spec: TuneSpec, row: dict, metric: str) -> float:
    """A candidate's score on ``metric``: (1 − worst)·mean + worst·(worst draw)."""
    return (1.0 - spec.worst) * row[f"{metric}_mean"] + spec.worst * row[f"{metric}_worst"]


@dataclass(frozen=True)
class Objective:
    """The cost of a candidate (its values in the order of ``spec.keys``); picklable, so a
    worker process or a Dask worker runs :meth:`evaluate`."""

    spec: TuneSpec

    def evaluate(self, values) -> dict:
        """The candidate's row: its gains, every metric's mean and worst over the draws, and
        ``cost_mean`` = Σ weight·mean, ``cost_worst`` = Σ weight·worst, ``cost`` = their mix
        by ``worst``. A draw that diverged (NaN) makes the metric and the cost NaN."""
        spec = self.spec
        columns = run_chunk(spec.candidate(values), 0, spec.runs.runs)
        row: dict = dict(spec.gains(values))
        for metric in metric_names(spec.runs):
            found = np.asarray(columns[metric], dtype=float)
            row[f"{metric}_mean"] = float(np.mean(found))
            row[f"{metric}_worst"] = float(np.max(found))
        for stat in STATS:  # weight 0 leaves a metric out, even a NaN one
            row[f"cost_{stat}"] = float(sum(w * row[f"{m}_{stat}"] for m, w in spec.weights
                                            if w))
        row["cost"] = (1.0 - spec.worst) * row["cost_mean"] + spec.worst * row["cost_worst"]
        return row

    def __call__(self, values) -> float:
        return energy(self.evaluate(values))


def energy(row: dict) -> float:
    """What the optimizer minimizes: the cost, +inf for a NaN one (a diverged draw)."""
    return row["cost"] if math.isfinite(row["cost"]) else math.inf


class _Generations:
    """``differential_evolution``'s map: each population goes to the engine as one round of
    tasks, a candidate a task; the rows are kept for the table, the paper's gains first
    (evaluated in the first round, beside the first population). DE's own wrapper of the
    objective is not shipped: the rows carry more than the energy it returns."""

    def __init__(self, engine: Engine, objective: Objective, done: Callable[[int], None]):
        self.engine, self.objective, self.done = engine, objective, done
        self.rows: list[dict] = []
        self.generation = 0

    def __call__(self, func, population) -> list[float]:
        del func
        candidates = [np.asarray(x, dtype=float) for x in population]
        if not self.rows:
            candidates.insert(0, np.asarray(self.objective.spec.paper()))
        rows = self.engine.map(self.objective.evaluate, candidates, self.done)
        for row in rows:
            row["generation"] = self.generation
        if not self.rows:
            rows[0]["generation"] = PAPER_GENERATION
            self.rows.append(rows.pop(0))
        self.rows += rows
        self.generation += 1
        return [energy(row) for row in rows]


@dataclass
class TuneResult:
    """What a tuning found: every row (the paper's first), which one was chosen, the
    optimizer's account."""

    spec: TuneSpec
    rows: list  #: one dict per evaluation, in evaluation order; rows[0] = the paper's gains
    chosen: int  #: index in ``rows`` of the chosen gains
    message: str  #: the optimizer's
    generations: int
    versions: dict

    @property
    def paper(self) -> dict:
        return self.rows[0]

    @property
    def best(self) -> dict:
        return self.rows[self.chosen]


def _check_output(output: Path) -> None:
    if output.exists() and (not output.is_dir() or any(output.iterdir())):
        raise OutputError(f"{output} is not an empty folder: give another --output")


def _search(spec: TuneSpec, engine: Engine, done: Callable[[int], None]):
    """The optimizer's result and every row, the paper's first."""
    from scipy.optimize import differential_evolution

    objective = Objective(spec)
    inside = all(low <= v <= high for (_, low, high), v in zip(spec.bounds, spec.paper()))
    generations = _Generations(engine, objective, done)
    found = differential_evolution(
        objective, [(low, high) for _, low, high in spec.bounds], maxiter=spec.maxiter,
        popsize=spec.popsize, tol=spec.tol, mutation=spec.mutation,
        recombination=spec.recombination, rng=np.random.default_rng(spec.runs.seed),
        polish=False, init="latinhypercube", updating="deferred", workers=generations,
        x0=np.asarray(spec.paper()) if inside else None)
    return found, generations.rows


def tune(spec: TuneSpec, output: Path, workers: int | None = None, scheduler: str | None = None,
         dask_local: int | None = None, client=None,
         progress: Callable[[int, int], None] | bool = True) -> TuneResult:
    """Tune the gains of ``spec`` and write ``output`` (an absent or empty folder):
    ``evaluations.parquet``, ``pareto.png``, ``pareto.csv``, ``tuned.yaml``, ``tune.md``
    (:mod:`pam_arm_analysis.sweeps.tune_output`).

    ``workers``, ``scheduler``, ``dask_local``, ``client`` choose the engine as for
    :func:`~pam_arm_analysis.sweeps.sweep.sweep`; ``progress`` True draws a bar of the candidates
    on stderr (up to the budget: the optimizer may stop sooner), a callable gets (candidates
    done, budget).
    """
    from pam_arm_analysis.sweeps.tune_output import write  # it imports this module's row types

    output = Path(output)
    _check_output(output)
    with Engine(workers, scheduler, dask_local, client) as engine:
        versions = package_versions(("scipy",) + (("dask", "distributed") if engine.dask
                                                 else ()))
        report, close = progress_reporter(progress, 0, spec.budget + 1, unit="candidate")
        try:
            found, rows = _search(spec, engine, report)
        finally:
            close()
    for i, row in enumerate(rows):
        row["evaluation"] = i
    costs = [energy(row) for row in rows]
    chosen = 1 + int(np.argmin(costs[1:]))  # the first of the optimizer's best
    result = TuneResult(spec, rows, chosen, str(found.message), int(found.nit), versions)
    write(result, output)
    return result
