"""The figures of ``pam-arm report``: every run on shared axes, one PNG per quantity. No ROS
here.

:func:`draw` builds them (matplotlib :class:`~matplotlib.figure.Figure` objects by file
stem) so that what is drawn can be checked against the runs; :func:`figures` writes them.
Each stands alone as an image: a title, axis labels with units, and a legend naming the runs.
A run of many samples is drawn through its envelope (:func:`envelope`), so a chattering ΔP
shows its full band at a fraction of the points.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pam_arm_analysis.formatting import DEG
from pam_arm_analysis.loop.metrics import P0
from pam_arm_analysis.loop.simulate import Run
from pam_arm_analysis.loop.spectra import power_spectrum
from pam_arm_analysis.report.measures import RunMeasures, scored

__all__ = ["draw", "figures", "envelope", "FIGURES"]

#: File stem → what the figure shows, in the order the report lists them.
FIGURES = {
    "tracking": "q and q_d",
    "error": "tracking error e",
    "delta_p": "ΔP commanded and applied",
    "surface": "sliding variable s",
    "phase": "phase plane (e, ė)",
    "spectrum": "ΔP spectrum",
    "pressures": "muscle pressures",
}
#: Most points a trace is drawn with: beyond, its min/max envelope per bin.
POINTS = 4000


def envelope(t: np.ndarray, x: np.ndarray, points: int = POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) with at most ``points`` samples: the min and the max of each bin, in time
    order, so that a trace keeps its extremes (a chattering band stays a band).
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    bins = points // 2
    if len(t) <= points:
        return t, x
    edges = np.linspace(0, len(t), bins + 1).astype(int)
    out_t, out_x = np.empty(2 * bins), np.empty(2 * bins)
    for b, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        seg = x[lo:hi]
        i, j = lo + int(np.nanargmin(seg)), lo + int(np.nanargmax(seg))
        first, second = (i, j) if i <= j else (j, i)
        out_t[2 * b], out_t[2 * b + 1] = t[first], t[second]
        out_x[2 * b], out_x[2 * b + 1] = x[first], x[second]
    return out_t, out_x


def _figure(title: str, xlabel: str, ylabel: str) -> tuple[Figure, object]:
    fig = Figure(figsize=(11.0, 4.2), dpi=100, layout="constrained")
    ax = fig.subplots()
    ax.set_title(title, fontsize=12)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _over_time(runs: list[tuple[RunMeasures, Run]], title: str, ylabel: str,
               values: Callable[[Run], np.ndarray], scale: float = 1.0) -> Figure:
    fig, ax = _figure(title, "t [s]", ylabel)
    for i, (m, run) in enumerate(runs):
        ax.plot(*_scaled(envelope(run.t, values(run)), scale), f"C{i}", lw=0.9, label=m.name)
    ax.legend(loc="best", fontsize=9)
    return fig


def _scaled(tx: tuple[np.ndarray, np.ndarray], scale: float) -> tuple[np.ndarray, np.ndarray]:
    return tx[0], tx[1] * scale


def _tracking(runs) -> Figure:
    fig, ax = _figure("Tracking: q (solid) and q_d (dashed) of each run", "t [s]", "angle [°]")
    for i, (m, run) in enumerate(runs):
        ax.plot(*_scaled(envelope(run.t, run.q_d), DEG), f"C{i}--", lw=1.0, alpha=0.7)
        ax.plot(*_scaled(envelope(run.t, run.q), DEG), f"C{i}", lw=0.9,
                label=f"{m.name} (q {'true' if run.truth else 'measured'})")
    ax.legend(loc="best", fontsize=9)
    return fig


def _delta_p(runs) -> Figure:
    fig, ax = _figure("ΔP: commanded (solid) and applied ΔP_a (dashed, from plant_state)",
                      "t [s]", "ΔP [kPa]")
    for i, (m, run) in enumerate(runs):
        ax.plot(*envelope(run.t, run.delta_p), f"C{i}", lw=0.8, label=f"{m.name} commanded")
        if run.acting is not None:
            ax.plot(*envelope(run.t, run.acting), f"C{i}--", lw=0.8, label=f"{m.name} applied")
    for level, label in ((P0, f"±P0 = {P0:g} kPa"), (-P0, None)):
        ax.axhline(level, color="0.5", lw=0.8, ls=":", label=label)
    ax.legend(loc="best", fontsize=9)
    return fig


def _phase(runs) -> Figure:
    fig, ax = _figure("Phase plane: e against ė, with the surface s = ė + λe = 0 for λ = 1",
                      "e [rad]", "ė [rad/s]")
    for i, (m, run) in enumerate(runs):
        ax.plot(np.asarray(run.e)[::max(1, len(run.e) // POINTS)],
                np.asarray(run.e_dot)[::max(1, len(run.e) // POINTS)], f"C{i}", lw=0.8,
                label=m.name)
    lo, hi = ax.get_xlim()
    ax.plot([lo, hi], [-lo, -hi], color="0.4", lw=0.8, ls=":", label="s = 0 (λ = 1)")
    ax.set_xlim(lo, hi)
    ax.legend(loc="best", fontsize=9)
    return fig


def _spectrum(runs) -> Figure:
    fig, ax = _figure("ΔP power spectral density over the settled window (Welch, 1 s Hann)",
                      "frequency [Hz]", "PSD [kPa²/Hz]")
    for i, (m, run) in enumerate(runs):
        f, p = power_spectrum(run.t, run.delta_p, m.settle)
        if len(f):
            ax.loglog(f[1:], np.maximum(p[1:], 1e-12), f"C{i}", lw=0.8, label=m.name)
    ax.axvline(10.0, color="0.4", lw=0.8, ls=":", label="10 Hz")
    ax.legend(loc="best", fontsize=9)
    return fig


def _pressures(runs) -> Figure | None:
    have = [(m, run) for m, run in runs if run.pressures is not None]
    if not have:
        return None
    fig, ax = _figure("Muscle pressures: P_b (solid) and P_t (dashed)", "t [s]",
                      "pressure [kPa]")
    for i, (m, run) in enumerate(have):
        ax.plot(*envelope(run.t, run.pressures[:, 0]), f"C{i}", lw=0.8, label=f"{m.name} P_b")
        ax.plot(*envelope(run.t, run.pressures[:, 1]), f"C{i}--", lw=0.8, label=f"{m.name} P_t")
    ax.axhline(0.0, color="0.4", lw=0.8, ls=":")
    ax.legend(loc="best", fontsize=9)
    return fig


def draw(runs: list[tuple[RunMeasures, Run]]) -> dict[str, Figure]:
    """The figures of :data:`FIGURES` for ``runs`` (measures with their run), by file stem;
    ``pressures`` only when a run has them.
    """
    runs = [(m, scored(run)) for m, run in runs]
    out = {
        "tracking": _tracking(runs),
        "error": _over_time(runs, "Tracking error e = q − q_d", "e [rad]", lambda r: r.e),
        "delta_p": _delta_p(runs),
        "surface": _over_time(runs, "Sliding variable s = ė + λe (the controller's)",
                              "s [rad/s]", lambda r: r.s),
        "phase": _phase(runs),
        "spectrum": _spectrum(runs),
    }
    pressures = _pressures(runs)
    if pressures is not None:
        out["pressures"] = pressures
    return out


def figures(runs: list[tuple[RunMeasures, Run]], output: Path) -> list[str]:
    """Write :func:`draw`'s figures as ``output/<stem>.png``; returns the stems written."""
    written = []
    for stem, fig in draw(runs).items():
        fig.savefig(output / f"{stem}.png")
        written.append(stem)
    return written
