"""Robust gain tuning (``pam-arm tune``): SciPy's differential evolution over controller
gains, every candidate scored on the same Monte Carlo draws. No ROS here.

A candidate is one point of a sweep: its draws go through
:func:`~pam_arm_analysis.sweeps.sweep.run_chunk` as one vectorised batch (the very runs a sweep
of those gains would make, draw for draw), and the optimizer's population is one round of
tasks of an :class:`~pam_arm_analysis.sweeps.engine.Engine` per generation (``workers=`` of
``differential_evolution``, ``updating='deferred'``), on local processes or Dask. A
candidate's numbers depend on its gains and the spec only, and the optimizer's own draws on
the seed, so the same spec gives the same evaluations and the same gains whatever the
workers.

Before the optimizer starts, one round scores the paper's gains (the schema's defaults: the
baseline, the table's first row) and checks the bounds: each bound, the other gains at the
paper's (clipped to their bounds), must give a finite cost on the spec's draws, or the spec
is refused (a run that diverges or a number that overflows at a bound would leave the
optimizer nothing to compare). The baseline is also one member of the first population
(``x0``) when it lies within the bounds. The chosen gains are the least cost of the
optimizer's, unless none is below the baseline's: then the baseline is chosen, and the
output says so. A tuning is never worse than its baseline.

Ctrl-C keeps what was evaluated: the files are written with the candidates so far (the
unfinished generation's finished candidates included) and the best of them, then the
interrupt goes on to the caller.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_arm_analysis.sweeps.engine import Engine, need_extra, progress_reporter
from pam_arm_analysis.sweeps.errors import OutputError
from pam_arm_analysis.sweeps.sweep import metric_names, package_versions, run_chunk
from pam_arm_analysis.sweeps.sweep_spec import fail
from pam_arm_analysis.sweeps.tune_output import TuneResult, write
from pam_arm_analysis.sweeps.tune_spec import STATS, TuneSpec

__all__ = ["Objective", "tune", "energy", "bound_candidates", "PAPER_GENERATION"]

#: ``generation`` of the paper's gains in the table (the optimizer's first population is 0).
PAPER_GENERATION = -1


@dataclass(frozen=True)
class Objective:
    """The cost of a candidate (its values in the order of ``spec.keys``); picklable, so a
    worker process or a Dask worker runs :meth:`evaluate`.
    """

    spec: TuneSpec

    def evaluate(self, values) -> dict:
        """The candidate's row: its gains, every metric's mean and worst over the draws, and
        ``cost_mean`` = Σ weight·mean, ``cost_worst`` = Σ weight·worst, ``cost`` = their mix
        by ``worst``. A draw that diverged (NaN) makes the metric and the cost NaN.
        """
        spec = self.spec
        # Gains that overflow are what a search meets: they show as the row's inf or NaN.
        with np.errstate(all="ignore"):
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


def bound_candidates(spec: TuneSpec) -> list[tuple[str, str, tuple]]:
    """(key, ``low`` or ``high``, values) of each bound checked before the optimizer: that
    bound, the other gains at the paper's clipped to their bounds.
    """
    centre = [min(max(v, low), high) for (_, low, high), v in zip(spec.bounds, spec.paper())]
    out = []
    for i, (key, low, high) in enumerate(spec.bounds):
        for side, value in (("low", low), ("high", high)):
            values = list(centre)
            values[i] = value
            out.append((key, side, tuple(values)))
    return out


class _Search:
    """The rounds of a tuning on the engine, and every row they gave so far: the baseline
    (with the bound checks), then each population of ``differential_evolution`` (its map,
    a candidate a task; DE's own wrapper of the objective is not shipped: the rows carry more
    than the energy it returns). A row is kept as soon as its task is done, so that an
    interrupt loses only what was still running.
    """

    def __init__(self, spec: TuneSpec, engine: Engine, done: Callable[[int], None]):
        self.spec, self.engine, self.done = spec, engine, done
        self.objective = Objective(spec)
        self.rows: list[dict] = []  #: the baseline first, then the optimizer's, as they came
        self.generation = 0
        self.found = None  #: DE's result, once it ends

    def _round(self, candidates: list, generation: int) -> list[dict]:
        """The rows of ``candidates``, in their order, each kept in :attr:`rows` (with its
        ``evaluation`` and ``generation``) as it finishes.
        """
        first = len(self.rows) if generation != PAPER_GENERATION else 0
        out: list = [None] * len(candidates)
        for i, row in self.engine.as_completed(self.objective.evaluate, candidates):
            row.update(evaluation=first + i, generation=generation)
            out[i] = row
            if generation != PAPER_GENERATION or i == 0:
                self.rows.append(row)
            self.done(1)
        return out

    def check(self) -> None:
        """Score the baseline and check every bound (module docstring); SpecError naming the
        first bound without a finite cost.
        """
        checks = bound_candidates(self.spec)
        rows = self._round([self.spec.paper()] + [v for _, _, v in checks], PAPER_GENERATION)
        for (key, side, values), row in zip(checks, rows[1:]):
            if not math.isfinite(row["cost"]):
                shown = ", ".join(f"{k.partition(':')[2]} = {v!r}"
                                  for k, v in zip(self.spec.keys, values))
                fail(f"tune: {key}", f"the {side} bound gives no finite cost ({shown}: "
                     f"cost {row['cost']!r}; a run diverged or a number overflowed): each "
                     "bound, the other gains at the paper's, must be gains the closed loop "
                     "can run: narrow the bounds")

    def __call__(self, func, population) -> list[float]:
        del func
        rows = self._round([np.asarray(x, dtype=float) for x in population], self.generation)
        self.generation += 1
        return [energy(row) for row in rows]

    def run(self) -> None:
        """The optimizer, from the first population to its end."""
        from scipy.optimize import differential_evolution

        spec = self.spec
        inside = all(low <= v <= high for (_, low, high), v in zip(spec.bounds, spec.paper()))
        self.found = differential_evolution(
            self.objective, [(low, high) for _, low, high in spec.bounds],
            maxiter=spec.maxiter, popsize=spec.popsize, tol=spec.tol, mutation=spec.mutation,
            recombination=spec.recombination, rng=np.random.default_rng(spec.runs.seed),
            polish=False, init="latinhypercube", updating="deferred", workers=self,
            x0=np.asarray(spec.paper()) if inside else None)

    def result(self, versions: dict) -> TuneResult:
        """What was found so far: the least cost of the optimizer's rows if it is below the
        baseline's, else the baseline.
        """
        rows = sorted(self.rows, key=lambda r: r["evaluation"])
        costs = [energy(row) for row in rows]
        best = 1 + int(np.argmin(costs[1:])) if len(costs) > 1 else 0
        chosen = best if costs[best] < costs[0] else 0
        if self.found is None:
            message, generations = (f"interrupted in generation {self.generation}, after "
                                    f"{len(self.rows) - 1} candidates"), self.generation
        else:
            message, generations = str(self.found.message), int(self.found.nit)
        return TuneResult(self.spec, rows, chosen, message, generations, versions,
                          checked=2 * len(self.spec.bounds))


def _check_output(output: Path) -> None:
    if output.exists() and (not output.is_dir() or any(output.iterdir())):
        raise OutputError(f"{output} is not an empty folder: give another --output")


def tune(spec: TuneSpec, output: Path, workers: int | None = None, scheduler: str | None = None,
         dask_local: int | None = None, client=None,
         progress: Callable[[int, int], None] | bool = True) -> TuneResult:
    """Tune the gains of ``spec`` and write ``output`` (an absent or empty folder):
    ``evaluations.parquet``, ``pareto.png``, ``pareto.csv``, ``tuned.yaml``, ``tune.md``
    (:mod:`pam_arm_analysis.sweeps.tune_output`).

    ``workers``, ``scheduler``, ``dask_local``, ``client`` choose the engine as for
    :func:`~pam_arm_analysis.sweeps.sweep.sweep`; ``progress`` True draws a bar of the
    candidates on stderr (the baseline, the bounds checked, then the optimizer's up to its
    budget: it may stop sooner), a callable gets (candidates done, that total). SpecError if
    a bound cannot run, before anything is written; on KeyboardInterrupt the candidates so
    far are written (if the optimizer had started), then it is raised again.
    """
    dask = bool(client is not None or scheduler or dask_local)
    need_extra("pam-arm tune", ("pyarrow", "scipy") + (("tqdm",) if progress is True else ())
               + (("distributed",) if dask else ()))
    output = Path(output)
    _check_output(output)
    interrupted = False
    with Engine(workers, scheduler, dask_local, client) as engine:
        versions = package_versions(("scipy",) + (("dask", "distributed") if engine.dask
                                                 else ()))
        total = 1 + len(bound_candidates(spec)) + spec.budget
        report, close = progress_reporter(progress, 0, total, unit="candidate")
        search = _Search(spec, engine, report)
        try:
            search.check()
        except BaseException:
            close(False)
            raise
        try:
            search.run()
        except KeyboardInterrupt:
            interrupted = True
        finally:
            close()
    result = search.result(versions)
    write(result, output)
    if interrupted:
        raise KeyboardInterrupt
    return result
