"""The figures of the robustness maps: per map, the median and the worst draw of each cell,
a panel per law, with the edge of the cells that track and eq. 30 where it applies. No ROS
here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from pam_arm_analysis.formatting import LABEL, fmt
from pam_arm_analysis.paper.studies.robustness.study import (
    W_MIN,
    Definition,
    Result,
    eq30_lambda_min,
)
from pam_arm_analysis.sweeps.sweep_map import heatmap

__all__ = ["draw", "figures"]


def _position(values, v) -> np.ndarray:
    """Where the values ``v`` fall on a map's axis of positive ``values`` in the map's
    coordinates (cell i at i, log-spaced between cells and on half a cell beyond each end);
    NaN off the map.
    """
    logs, v = np.log(np.asarray(values, float)), np.asarray(v, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lv = np.log(v)
    low = logs[0] - (logs[1] - logs[0]) / 2
    high = logs[-1] + (logs[-1] - logs[-2]) / 2
    edges = np.concatenate(([low], logs, [high]))
    at = np.concatenate(([-0.5], np.arange(len(logs)), [len(logs) - 0.5]))
    return np.interp(lv, edges, at, left=np.nan, right=np.nan)


def _eq30(ax, d: Definition) -> None:
    """Eq. 30 on a map of W (x) × λ (y): the curve λ = λ_min(W) and the line W = Φ/Γm."""
    ends = np.log(d.x.values)
    half = ((ends[1] - ends[0]) / 2, (ends[-1] - ends[-2]) / 2)
    ws = np.exp(np.linspace(ends[0] - half[0], ends[-1] + half[1], 400))
    ax.plot(_position(d.x.values, ws), _position(d.y.values, eq30_lambda_min(ws)), color="C3",
            lw=2, label="eq. 30: λ = λ_min(W)")
    ax.axvline(float(_position(d.x.values, W_MIN)), color="C3", ls="--", lw=1.5,
               label=f"eq. 30: W = Φ/Γm = {W_MIN:.3f}")


def _boundary(ax, tracks: np.ndarray) -> None:
    """White edges between the cells that track and those that do not."""
    segments = []
    rows, cols = tracks.shape
    for i in range(rows):
        for j in range(cols):
            if j + 1 < cols and tracks[i, j] != tracks[i, j + 1]:
                segments.append([(j + 0.5, i - 0.5), (j + 0.5, i + 0.5)])
            if i + 1 < rows and tracks[i, j] != tracks[i + 1, j]:
                segments.append([(j - 0.5, i + 0.5), (j + 0.5, i + 0.5)])
    ax.add_collection(LineCollection(segments, colors="w", linewidths=2.5))


def _norm(rm: Result, d: Definition) -> LogNorm:
    """One colour scale for every panel of a map [mrad]."""
    cells = np.concatenate([np.ravel(a) for m in rm.maps[d.name].values()
                            for a in (m.median, m.worst)]) * 1e3
    cells = cells[np.isfinite(cells) & (cells > 0)]
    return LogNorm(*((cells.min(), cells.max()) if len(cells) else (1e-3, 1e3)))


def draw(rm: Result, name: str) -> Figure:
    """The figure of map ``name``: the median (top) and the worst draw (bottom) of each cell,
    CSMC on the left, STA on the right, RMS e in mrad; white edges around the cells that
    track.
    """
    d = rm.definition(name)
    laws = list(rm.maps[name])
    fig = Figure(figsize=(13.0 if len(laws) > 1 else 8.0, 8.8), dpi=100, layout="constrained")
    axes = fig.subplots(2, len(laws), sharex=True, sharey=True, squeeze=False)
    fig.suptitle(f"{d.title}: RMS e over t ≥ {rm.settle:g} s of {rm.duration:g} s of the "
                 f"sines, {rm.draws} draws a cell [mrad]", fontsize=13)
    norm = _norm(rm, d)
    for col, law in enumerate(laws):
        m = rm.maps[name][law]
        for row, (what, data) in enumerate((("median", m.median), ("worst draw", m.worst))):
            ax = axes[row, col]
            image = heatmap(ax, data * 1e3, d.x.ticks(), d.y.ticks(), norm,
                            lambda v: fmt(v, 2))
            ax.set_title(f"{LABEL[law]}, {what}")
            _boundary(ax, rm.tracks(m))
            if d.eq30:
                _eq30(ax, d)
        axes[1, col].set_xlabel(d.x.label)
    for row in range(2):
        axes[row, 0].set_ylabel(d.y.label)
    fig.colorbar(image, ax=axes, label="RMS e [mrad]")
    edge = Line2D([], [], color="w", lw=2.5,
                  label=f"edge of the cells that track (worst ≤ {fmt(rm.threshold * 1e3)} mrad)")
    fig.legend(handles=[edge, *axes[0, 0].get_lines()], loc="outside lower center",
               ncols=3 if len(laws) > 1 else 1, fontsize=9, facecolor="0.6")
    return fig


def figures(rm: Result, folder: Path) -> list[str]:
    """Write each map's :func:`draw` as its :attr:`Definition.picture` into ``folder``; their
    file names, in the maps' order.
    """
    for d in rm.definitions:
        draw(rm, d.name).savefig(Path(folder) / d.picture, dpi=100)
    return [d.picture for d in rm.definitions]
