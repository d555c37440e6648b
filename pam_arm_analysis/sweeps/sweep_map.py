"""Robustness maps: one metric of a sweep over two of its grid keys, as heatmaps of the median
and of the worst run of every cell, and as a table. No ROS here.

A cell (x, y) holds every run whose point has those two values: all its Monte Carlo draws,
and the points of the other grid keys too, so that "worst" is the worst over everything the
sweep varied besides x and y. Every metric of the table is better lower (errors,
chattering, pressure), so the worst is the largest; a diverged run's NaN or inf shows as
such, never hidden by the median.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from pam_arm_analysis.sweeps.errors import SpecError
from pam_arm_analysis.sweeps.sweep import metric_names
from pam_arm_analysis.sweeps.sweep_spec import SweepSpec

__all__ = ["Map", "check_map", "compute_map", "write_map", "map_stem", "heatmap"]


@dataclass(frozen=True)
class Map:
    """``metric`` over grid keys ``x`` (columns) and ``y`` (rows); arrays of (len(ys), len(xs))."""

    x: str
    y: str
    metric: str
    xs: tuple  #: the values of x, in the grid's order
    ys: tuple  #: the values of y, in the grid's order
    median: np.ndarray  #: median over the cell's runs
    worst: np.ndarray  #: largest over the cell's runs
    runs: np.ndarray  #: how many runs each cell holds


def check_map(spec: SweepSpec, x: str, y: str, metric: str) -> None:
    """SpecError unless x and y are two grid keys of ``spec`` and ``metric`` a table metric."""
    keys = [k for k, _ in spec.grid]
    for name, key in (("X", x), ("Y", y)):
        if key not in keys:
            raise SpecError(f"--map {name} = {key!r}: not a grid key; the grid has "
                            f"{', '.join(keys)}")
    if x == y:
        raise SpecError(f"--map: X and Y are both {x!r}: give two grid keys")
    if metric not in metric_names(spec):
        raise SpecError(f"--map METRIC = {metric!r}: must be one of "
                        f"{', '.join(metric_names(spec))}")


def _label(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def compute_map(spec: SweepSpec, table: dict, x: str, y: str, metric: str) -> Map:
    """The map of ``metric`` over ``x`` × ``y`` from a sweep's table (column → list)."""
    check_map(spec, x, y, metric)
    grid = dict(spec.grid)
    xs, ys = grid[x], grid[y]
    # Cells by position in the grid's own lists: values may be lists (arrays), unhashable.
    col = np.array([xs.index(tuple(v) if isinstance(v, list) else v) for v in table[x]])
    row = np.array([ys.index(tuple(v) if isinstance(v, list) else v) for v in table[y]])
    values = np.asarray(table[metric], dtype=float)
    shape = (len(ys), len(xs))
    median, worst, runs = np.full(shape, np.nan), np.full(shape, np.nan), np.zeros(shape, int)
    for i in range(len(ys)):
        for j in range(len(xs)):
            cell = values[(row == i) & (col == j)]
            runs[i, j] = len(cell)
            if len(cell):
                median[i, j], worst[i, j] = np.median(cell), np.max(cell)
    return Map(x, y, metric, tuple(xs), tuple(ys), median, worst, runs)


def map_stem(m: Map) -> str:
    """File stem of a map.

    For example ``rms_error-pam_arm_controller.sta.gain-pam_arm_sim.uncertainty``.
    """
    return "-".join((m.metric, m.x.replace(":", "."), m.y.replace(":", ".")))


def heatmap(ax, data: np.ndarray, xticks: list[str], yticks: list[str], norm: Normalize,
            text: Callable[[float], str] = "{:.3g}".format) -> AxesImage:
    """One map's cells on ``ax``: colours by ``norm``, each cell's value written in it (white
    on the dark half of the scale), the grid's values as ticks; NaN cells grey.
    """
    cmap = colormaps["viridis"].with_extremes(bad="0.8")
    image = ax.imshow(data, origin="lower", aspect="auto", norm=norm, cmap=cmap)
    ax.set_xticks(range(len(xticks)), xticks)
    ax.set_yticks(range(len(yticks)), yticks)
    for i in range(data.shape[0]):
        for j in range(data.shape[1]):
            ax.text(j, i, text(data[i, j]), ha="center", va="center", fontsize=8,
                    color="w" if norm(data[i, j]) < 0.5 else "k")
    return image


def _figure(m: Map) -> Figure:
    fig = Figure(figsize=(12.0, 4.8), dpi=100, layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    fewest, most = int(m.runs.min()), int(m.runs.max())
    count = f"{fewest}" if fewest == most else f"{fewest}-{most}"
    fig.suptitle(f"{m.metric} over {m.x} × {m.y} ({count} runs a cell)")
    finite = np.concatenate([a[np.isfinite(a)] for a in (m.median, m.worst)])
    norm = Normalize(*((finite.min(), finite.max()) if len(finite) else (0.0, 1.0)))
    for ax, name, data in ((axes[0], "median", m.median), (axes[1], "worst run", m.worst)):
        image = heatmap(ax, data, [_label(v) for v in m.xs], [_label(v) for v in m.ys], norm)
        ax.set_title(name)
        ax.set_xlabel(m.x)
    axes[0].set_ylabel(m.y)
    fig.colorbar(image, ax=axes, label=m.metric)
    return fig


def write_map(m: Map, folder: Path) -> tuple[Path, Path]:
    """``folder/STEM.png`` (median and worst heatmaps) and ``folder/STEM.csv`` (one row per
    cell: x, y, runs, median, worst).
    """
    folder.mkdir(parents=True, exist_ok=True)
    png, table = folder / f"{map_stem(m)}.png", folder / f"{map_stem(m)}.csv"
    _figure(m).savefig(png)
    with table.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow([m.x, m.y, "runs", f"{m.metric} median", f"{m.metric} worst"])
        for i, yv in enumerate(m.ys):
            for j, xv in enumerate(m.xs):
                out.writerow([_label(xv), _label(yv), int(m.runs[i, j]),
                              repr(float(m.median[i, j])), repr(float(m.worst[i, j]))])
    return png, table
