"""What ``pam-arm tune`` writes: the table of every evaluation, the Pareto front of tracking
against chattering (figure and table), the tuned gains as a ROS parameters file, and a short
report against the paper's gains. No ROS here.

Files of the output folder:

* ``evaluations.parquet`` — one row per candidate (``evaluation`` 0 = the paper's gains,
  ``generation`` −1; then the optimizer's, ``generation`` 0 = its first population), its
  gains, every metric's ``_mean`` and ``_worst`` over the draws, ``cost_mean``,
  ``cost_worst``, ``cost``, ``chosen``; the spec and the versions in the file's metadata
  (keys ``pam_arm.tune.spec``, ``pam_arm.tune.versions``, YAML);
* ``pareto.png``, ``pareto.csv`` — the candidates that no other beats on both RMS e and
  ΔP's total variation, each scored as the cost scores it (mean and worst mixed);
* ``tuned.yaml`` — ``pam_arm_controller: ros__parameters:`` the base's controller
  parameters and the chosen gains (``pam-arm-controller --ros-args --params-file``);
* ``tune.md`` — the chosen gains against the paper's, with both their metrics on the same
  draws.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from matplotlib.figure import Figure

from pam_arm_analysis.formatting import fmt, table
from pam_arm_analysis.sweeps.sweep import metric_names
from pam_arm_analysis.sweeps.tune_spec import STATS, TuneSpec, score
from pam_arm_common.names import CONTROLLER_NODE

__all__ = ["TuneResult", "write", "summary", "pareto_front", "params_text", "TABLE",
           "FRONT_FIGURE", "FRONT_TABLE", "PARAMS", "REPORT"]

TABLE = "evaluations.parquet"
FRONT_FIGURE = "pareto.png"
FRONT_TABLE = "pareto.csv"
PARAMS = "tuned.yaml"
REPORT = "tune.md"
#: The front's two axes: tracking and chattering.
TRACKING, CHATTERING = "rms_error", "total_variation"


@dataclass
class TuneResult:
    """What a tuning found: every row (the baseline, the paper's gains, first), which one was
    chosen, the optimizer's account.
    """

    spec: TuneSpec
    rows: list  #: one dict per evaluation, in evaluation order; rows[0] = the paper's gains
    chosen: int  #: index in ``rows`` of the chosen gains: 0 when nothing beat the paper's
    message: str  #: the optimizer's, or how it was interrupted
    generations: int
    versions: dict
    checked: int = 0  #: candidates scored to check the bounds (not in ``rows``)

    @property
    def paper(self) -> dict:
        return self.rows[0]

    @property
    def best(self) -> dict:
        return self.rows[self.chosen]

    @property
    def improved(self) -> bool:
        """Whether a candidate beat the paper's gains (else they are the ones chosen)."""
        return self.chosen != 0

    @property
    def scored(self) -> int:
        """Every candidate scored: the rows and the bounds checked (the progress bar's)."""
        return len(self.rows) + self.checked


def pareto_front(x, y) -> list[int]:
    """Indices of the points no other point beats on both x and y (lower is better), by
    increasing x; non-finite points are left out, a repeated point is kept once.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    order = [i for i in np.lexsort((y, x)) if math.isfinite(x[i]) and math.isfinite(y[i])]
    front, lowest = [], math.inf
    for i in order:
        if y[i] < lowest:
            front.append(int(i))
            lowest = y[i]
    return front


def _columns(result: TuneResult) -> list[str]:
    spec = result.spec
    stats = [f"{m}_{s}" for m in metric_names(spec.runs) for s in STATS]
    return ["evaluation", "generation", "chosen", *spec.keys, *stats,
            "cost_mean", "cost_worst", "cost"]


def _write_table(result: TuneResult, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [{**row, "chosen": i == result.chosen} for i, row in enumerate(result.rows)]
    columns = {name: [row[name] for row in rows] for name in _columns(result)}
    data = pa.table(columns).replace_schema_metadata({
        "pam_arm.tune.spec": yaml.safe_dump(result.spec.to_dict(), sort_keys=False),
        "pam_arm.tune.versions": yaml.safe_dump(result.versions, sort_keys=False)})
    pq.write_table(data, path)


def _scores(result: TuneResult) -> tuple[np.ndarray, np.ndarray]:
    spec = result.spec
    return tuple(np.array([score(spec, row, m) for row in result.rows])
                 for m in (TRACKING, CHATTERING))


def _figure(result: TuneResult, front: list[int]) -> Figure:
    x, y = _scores(result)
    spec = result.spec
    fig = Figure(figsize=(9.0, 6.0), dpi=100, layout="constrained")
    ax = fig.subplots()
    mix = {0.0: "mean", 1.0: "worst draw"}.get(spec.worst, f"{1 - spec.worst:g}·mean + "
                                               f"{spec.worst:g}·worst")
    names = ", ".join(key.partition(":")[2] for key in spec.keys)
    fig.suptitle(f"Tuning {names}\ntracking against chattering, each the {mix} of "
                 f"{spec.runs.runs_per_point} draw(s)", fontsize=13)
    ax.scatter(x[1:] * 1e3, y[1:], s=10, color="0.6", label=f"{len(x) - 1} candidates")
    ax.plot(x[front] * 1e3, y[front], "C0o-", ms=5, lw=1.2, label="Pareto front")
    ax.plot(x[0] * 1e3, y[0], "ks", ms=9, label="the paper's gains")
    ax.plot(x[result.chosen] * 1e3, y[result.chosen], "C3*", ms=15, label="chosen (least cost)")
    finite = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    # Gains far apart give metrics decades apart: a log axis keeps the front readable.
    for values, set_scale in ((x, ax.set_xscale), (y, ax.set_yscale)):
        if finite.any() and values[finite].max() > 20 * values[finite].min():
            set_scale("log")
    ax.set_xlabel("RMS e [mrad]")
    ax.set_ylabel("ΔP total variation [kPa/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def _write_front(result: TuneResult, front: list[int], path: Path) -> None:
    x, y = _scores(result)
    with path.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["evaluation", *result.spec.keys, TRACKING, CHATTERING, "cost", "chosen"])
        for i in front:
            row = result.rows[i]
            out.writerow([i, *(repr(row[k]) for k in result.spec.keys), repr(float(x[i])),
                          repr(float(y[i])), repr(row["cost"]), i == result.chosen])


def params_text(result: TuneResult) -> str:
    """``tuned.yaml``: the controller's parameters of the base and the chosen gains."""
    spec = result.spec
    # An empty list is left out: ROS cannot type it (and it is the default).
    values = {k: v for k, v in spec.runs.to_dict()["base"].get(CONTROLLER_NODE, {}).items()
              if v != []}
    values.update({key.partition(":")[2]: result.best[key] for key in spec.keys})
    if result.improved:
        head = (f"# Gains tuned by pam-arm tune (cost {result.best['cost']!r}; the paper's "
                f"{result.paper['cost']!r}); see tune.md.\n")
    else:
        head = (f"# pam-arm tune found no gains of a lower cost than the paper's "
                f"({result.paper['cost']!r}): these are the paper's; see tune.md.\n")
    return head + yaml.safe_dump({CONTROLLER_NODE: {"ros__parameters": values}},
                                 sort_keys=False)


def _report(result: TuneResult) -> str:
    spec, paper, best = result.spec, result.paper, result.best
    runs = spec.runs
    draws = (f"{runs.draws} Monte Carlo draws (seed {runs.seed}, spread ±{runs.spread:g})"
             if runs.draws else "one run at the plant's own uncertainty (no draws)")
    terms = " + ".join(f"{w:g}·{m}" for m, w in spec.weights if w)
    lines = [f"# Tuned gains: {', '.join(spec.keys)}", "",
             f"{runs.profile}, {runs.duration:g} s (metrics over t ≥ {runs.settle:g} s), "
             f"{draws}, the same for every candidate. Cost = {terms}, each metric scored "
             f"{1 - spec.worst:g}·mean + {spec.worst:g}·worst over the draws. Differential "
             f"evolution: {len(result.rows) - 1} candidates in {result.generations} "
             f"generations ({result.message}), after the paper's gains and the "
             f"{result.checked} bounds checked.", ""]
    lines += table(["parameter", "bounds", "paper", "tuned"],
                   [[key, f"[{low:g}, {high:g}]", fmt(paper[key], 4), fmt(best[key], 4)]
                    for key, low, high in spec.bounds])
    lines += ["", "On the same draws:", ""]
    rows = [[name, fmt(paper[f"{name}_mean"]), fmt(paper[f"{name}_worst"]),
             fmt(best[f"{name}_mean"]), fmt(best[f"{name}_worst"])]
            for name in metric_names(runs)]
    rows.append(["cost", fmt(paper["cost_mean"]), fmt(paper["cost_worst"]),
                 fmt(best["cost_mean"]), fmt(best["cost_worst"])])
    lines += table(["metric", "paper mean", "paper worst", "tuned mean", "tuned worst"], rows)
    verdict = ("" if result.improved else " No candidate had a lower cost than the paper's "
               "gains: they are the ones chosen, and `tuned.yaml` holds them.")
    lines += ["", f"Cost (the mix): paper {fmt(paper['cost'], 4)}, tuned "
              f"{fmt(best['cost'], 4)}.{verdict}", "",
              f"Files: `{TABLE}` (every candidate), `{FRONT_FIGURE}` and `{FRONT_TABLE}` "
              f"(the Pareto front of {TRACKING} against {CHATTERING}), `{PARAMS}` "
              f"(`pam-arm-controller --ros-args --params-file {PARAMS}`).", "",
              "The spec, every default filled in:", "", "```yaml",
              yaml.safe_dump(spec.to_dict(), sort_keys=False).rstrip(), "```", ""]
    return "\n".join(lines)


def write(result: TuneResult, output: Path) -> dict[str, Path]:
    """Every file of the output folder (module docstring), by name."""
    output.mkdir(parents=True, exist_ok=True)
    paths = {name: output / name for name in (TABLE, FRONT_FIGURE, FRONT_TABLE, PARAMS,
                                              REPORT)}
    _write_table(result, paths[TABLE])
    front = pareto_front(*_scores(result))
    _figure(result, front).savefig(paths[FRONT_FIGURE])
    _write_front(result, front, paths[FRONT_TABLE])
    paths[PARAMS].write_text(params_text(result))
    paths[REPORT].write_text(_report(result))
    return paths


def summary(result: TuneResult, output: Path) -> str:
    """The command's last line: how many candidates were scored (as the progress bar counts
    them), what was chosen and where the report is.
    """
    gains = ", ".join(f"{key.partition(':')[2]} = {result.best[key]:.6g}"
                      for key in result.spec.keys)
    head = (f"{result.scored} candidates (the paper's gains, {result.checked} bounds checked, "
            f"{len(result.rows) - 1} of the optimizer): ")
    if not result.improved:
        return (f"{head}none beat the paper's gains ({gains}; cost "
                f"{result.paper['cost']:.6g}): {Path(output) / PARAMS} holds them; "
                f"{Path(output) / REPORT}")
    return (f"{head}{gains}; cost {result.best['cost']:.6g} (the paper's gains "
            f"{result.paper['cost']:.6g}); {Path(output) / REPORT}")
