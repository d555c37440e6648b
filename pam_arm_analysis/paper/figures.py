"""PNG figures like the paper's Figs. 4-24, CSMC beside STA, and of the side studies.
No ROS here.

:func:`draw` builds the figures (matplotlib :class:`~matplotlib.figure.Figure` objects, by
file stem), so that what is drawn can be checked against the runs; :func:`figures` writes
them as PNG files.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pam_arm_analysis.formatting import DEG, LABEL, fmt
from pam_arm_analysis.loop.metrics import P0, Metrics
from pam_arm_analysis.loop.simulate import Run
from pam_arm_analysis.paper.study import K2, STA_BOUND, Study, parameter
from pam_arm_common.names import CONTROLLER_NODE, PAPER_LAWS, run_name

__all__ = ["draw", "figures"]


def _figure(title: str, rows: int = 2) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(13.0, 3.4 * rows), dpi=100, layout="constrained")
    axes = fig.subplots(rows, 2, sharey="row", squeeze=False)
    fig.suptitle(title, fontsize=13)
    return fig, axes


def _window(run: Run, start: float, length: float) -> slice:
    t = np.asarray(run.t)
    return slice(int(np.searchsorted(t, start)), int(np.searchsorted(t, start + length)))


def _zoom_start(profile: str) -> float:
    return 50.0 if profile == "sines" else 40.0


def _grid(fig: Figure) -> Figure:
    for ax in fig.axes:
        ax.grid(True, alpha=0.3)
    return fig


def _pair(st: Study, profile: str) -> list[tuple[str, Run, Metrics]]:
    return [(LABEL[law], st.runs[run_name(law, profile)], st.metrics[run_name(law, profile)])
            for law in PAPER_LAWS]


def _angle(st: Study, profile: str, figs: str) -> Figure:
    fig, ax = _figure(f"Figs. {figs}: angle, {profile} — q vs q_d (top) and tracking error "
                      "|e| (bottom)")
    for col, (label, run, m) in enumerate(_pair(st, profile)):
        ax[0, col].plot(run.t, np.asarray(run.q_d) * DEG, "k--", lw=1.2, label="q_d")
        ax[0, col].plot(run.t, np.asarray(run.q) * DEG, "C0", lw=1.0, label="q")
        ax[0, col].set_title(label)
        ax[0, col].set_ylabel("angle [deg]")
        ax[0, col].legend(loc="best")
        ax[1, col].semilogy(run.t, np.maximum(np.abs(run.e), 1e-12), "C3", lw=0.6)
        ax[1, col].axhline(m.e_tolerance, color="k", ls=":", lw=1,
                           label=f"{m.e_tolerance} rad")
        ax[1, col].set_ylim(1e-8, 3.0)
        ax[1, col].set_ylabel("|e| [rad]")
        ax[1, col].set_xlabel("t [s]")
        ax[1, col].legend(loc="upper right")
    return _grid(fig)


def _zoomed(st: Study, profile: str, figs: str, what: str, unit: str,
            values: Callable[[Run], np.ndarray], limits: bool = False,
            desired: Callable[[Run], np.ndarray] | None = None) -> Figure:
    start = _zoom_start(profile)
    fig, ax = _figure(f"Figs. {figs}: {what}, {profile} — whole run (top), "
                      f"zoom on {start:g}-{start + 0.2:g} s (bottom)")
    for col, (label, run, _) in enumerate(_pair(st, profile)):
        y = values(run)
        w = _window(run, start, 0.2)
        for row, sl in ((0, slice(None)), (1, w)):
            a = ax[row, col]
            if desired is not None:
                a.plot(run.t[sl], desired(run)[sl], "k--", lw=1.0, label="desired")
            a.plot(run.t[sl], y[sl], "C0", lw=0.7 if row == 0 else 1.0, label=what)
            if limits and row == 0:
                for sign in (1, -1):
                    a.axhline(sign * P0, color="C3", ls=":", lw=1.2,
                              label="±P0 = 400 kPa" if sign > 0 else None)
            a.set_ylabel(f"{what} [{unit}]")
        ax[0, col].set_title(label)
        ax[1, col].set_xlabel("t [s]")
        ax[0, col].legend(loc="best", fontsize=8)
    return _grid(fig)


def _phase(st: Study) -> Figure:
    fig, ax = _figure("Figs. 17, 23: phase plane e–ė, steps — whole run (top), near the "
                      "origin (bottom); s = 0 is ė = −λe")
    for col, (label, run, _) in enumerate(_pair(st, "steps")):
        lam = parameter(run, CONTROLLER_NODE, "surface_slope", 1.0)
        e, ed = np.asarray(run.e), np.asarray(run.e_dot)
        for row, span in ((0, max(np.abs(e).max(), 0.2)), (1, 0.01)):
            a = ax[row, col]
            a.plot(e, ed, "C0", lw=0.7, label="(e, ė)")
            line = np.array([-span, span])
            a.plot(line, -lam * line, "C2", lw=1.2, label=f"s = 0: ė = −λe, λ = {lam:g}")
            a.plot(e[0], ed[0], "ko", label="t = 0")
            k20 = int(np.searchsorted(run.t, 20.0))
            if k20 < len(e):
                a.plot(e[k20], ed[k20], "ks", mfc="none", label="t = 20 s (100° step)")
            a.set_xlim(-span * 1.05, span * 1.05)
            a.set_ylabel("ė [rad/s]")
            a.set_xlabel("e [rad]")
        ax[1, col].set_ylim(-0.02, 0.02)
        ax[0, col].set_title(label)
        ax[0, col].legend(loc="best", fontsize=8)
    return _grid(fig)


def _surface(st: Study) -> Figure:
    fig, ax = _figure("Figs. 18, 24: sliding surface s = ė + λe, steps — s (top), |s| on a "
                      "log scale with the reaching threshold (bottom)")
    for col, (label, run, m) in enumerate(_pair(st, "steps")):
        ax[0, col].plot(run.t, run.s, "C0", lw=0.8)
        ax[0, col].set_ylabel("s [rad/s]")
        ax[0, col].set_title(label)
        a = ax[1, col]
        a.semilogy(run.t, np.maximum(np.abs(run.s), 1e-10), "C0", lw=0.6)
        a.axhline(m.s_threshold, color="k", ls=":", lw=1, label=f"|s| = {m.s_threshold} rad/s")
        for i, step in enumerate(m.steps):
            for t, style, name in ((step.time + step.reaching_time, "C3", "first reach"),
                                   (step.time + step.surface_settling_time, "C2", "settled")):
                if not math.isnan(t):
                    a.axvline(t, color=style, ls="--", lw=1, label=name if i == 0 else None)
                    ax[0, col].axvline(t, color=style, ls="--", lw=1)
        a.set_ylim(1e-9, 5.0)
        a.set_ylabel("|s| [rad/s]")
        a.set_xlabel("t [s]")
        a.legend(loc="lower right", fontsize=8)
    return _grid(fig)


def _extras_figure(st: Study) -> Figure | None:
    if K2 not in st.runs or STA_BOUND[1] not in st.runs:
        return None
    fig = Figure(figsize=(13.0, 4.2), dpi=100, layout="constrained")
    a, b = fig.subplots(1, 2)
    fig.suptitle("Side remarks of §3: CSMC with k = 2 (left), STA with the λ eq. 30 asks "
                 "for (right)", fontsize=13)
    w = _window(st.runs["csmc_sines"], 50.0, 0.1)
    for name, label in (("csmc_sines", "k = 1"), (K2, "k = 2")):
        run = st.runs[name]
        a.plot(run.t[w], run.delta_p[w], lw=1.0, label=f"{label}: TV "
               f"{fmt(st.metrics[name].total_variation)} kPa/s")
    a.set_xlabel("t [s]")
    a.set_ylabel("ΔP [kPa]")
    a.set_title("CSMC ΔP, sines, zoom on 50-50.1 s")
    a.legend(loc="best", fontsize=8)
    w = _window(st.runs["sta_steps"], 19.5, 6.0)
    for name, label in (("sta_steps", "λ = 2 (paper)"),
                        (STA_BOUND[1], f"λ = {fmt(st.eq30_gain)} (eq. 30)"),
                        ("csmc_steps", "CSMC, k = 1")):
        run = st.runs[name]
        b.plot(run.t[w], run.s[w], lw=1.2, label=label)
    b.axhline(0.0, color="k", lw=0.8)
    b.set_xlabel("t [s]")
    b.set_ylabel("s [rad/s]")
    b.set_title("s after the 100° step at 20 s")
    b.legend(loc="best", fontsize=8)
    return _grid(fig)


def _monte_carlo_figure(st: Study) -> Figure | None:
    if not st.monte_carlo:
        return None
    fig = Figure(figsize=(13.0, 4.2), dpi=100, layout="constrained")
    a, b = fig.subplots(1, 2)
    mc = st.monte_carlo
    fig.suptitle(f"Monte Carlo, sines: {mc['csmc']['runs']} runs per law, each δ_i within "
                 f"±{100 * mc['csmc']['uncertainty']:g} %", fontsize=13)
    for ax, key in ((a, "rms_error"), (b, "total_variation")):
        logs = {law: np.log10(np.maximum(np.asarray(mc[law][key]), 1e-300))
                for law in PAPER_LAWS}
        bins = np.histogram_bin_edges(np.concatenate(list(logs.values())), bins=80)
        for law, values in logs.items():
            ax.hist(values, bins=bins, alpha=0.7, label=LABEL[law])
    a.set_xlabel(f"log10 RMS e over t ≥ {mc['csmc']['settle']:g} s [rad]")
    b.set_xlabel("log10 total variation of ΔP [kPa/s]")
    for ax in (a, b):
        ax.set_ylabel("runs")
        ax.legend()
    return _grid(fig)


def _drawings(st: Study) -> Iterator[tuple[str, Figure]]:
    """The figures one at a time, by file stem, in the report's order."""
    dp = lambda run: np.asarray(run.delta_p)  # noqa: E731
    qdot = lambda run: np.asarray(run.qdot)  # noqa: E731
    tau = lambda run: np.asarray(run.tau)  # noqa: E731
    yield "fig04_09_angle_sines", _angle(st, "sines", "4, 9")
    yield "fig05_10_velocity_sines", _zoomed(st, "sines", "5, 10", "velocity q̇", "rad/s", qdot,
                                             desired=lambda r: np.asarray(r.qdot_d))
    yield "fig06_11_delta_p_sines", _zoomed(st, "sines", "6, 11", "ΔP", "kPa", dp, limits=True)
    yield "fig07_12_torque_sines", _zoomed(st, "sines", "7, 12", "torque τ", "N·m", tau)
    yield "fig13_19_angle_steps", _angle(st, "steps", "13, 19")
    yield "fig14_20_velocity_steps", _zoomed(st, "steps", "14, 20", "velocity q̇", "rad/s", qdot)
    yield "fig15_21_delta_p_steps", _zoomed(st, "steps", "15, 21", "ΔP", "kPa", dp, limits=True)
    yield "fig16_22_torque_steps", _zoomed(st, "steps", "16, 22", "torque τ", "N·m", tau)
    yield "fig17_23_phase_steps", _phase(st)
    yield "fig18_24_surface_steps", _surface(st)
    for stem, side in (("extra_gains", _extras_figure), ("monte_carlo", _monte_carlo_figure)):
        fig = side(st)
        if fig is not None:
            yield stem, fig


def draw(st: Study) -> dict[str, Figure]:
    """The figures, by file stem: like the paper's Figs. 4-24, CSMC (left) beside STA
    (right), then the side studies' (where the study has them).
    """
    return dict(_drawings(st))


def figures(st: Study, folder: Path) -> list[Path]:
    """Write the figures of :func:`draw` into ``folder`` as ``<stem>.png``, one at a time."""
    out = []
    for stem, fig in _drawings(st):
        path = Path(folder) / f"{stem}.png"
        fig.savefig(path, dpi=100)
        out.append(path)
    return out
