"""The figures of the rig study: the feasible workspace, every law on every rig level, and
saturation, windup and recovery on the feasible steps. No ROS here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pam_arm_analysis.formatting import DEG
from pam_arm_analysis.loop.scenarios import RIG_LEVELS
from pam_arm_analysis.paper.studies.rig.study import TRACE_LEVEL, Result
from pam_arm_analysis.paper.studies.rig.workspace import holding_pressure, reference_ranges
from pam_arm_analysis.paper.studies.tracking import LOST
from pam_arm_common.names import PROFILES
from pam_arm_sim.model import preset

__all__ = ["draw", "figures"]


def _workspace_figure(st: Result) -> Figure:
    fig = Figure(figsize=(13.0, 4.6), dpi=100, layout="constrained")
    ax = fig.subplots()
    q = np.linspace(0.0, math.pi, 721)
    nominal = preset("paper")
    for u, style in ((-0.05, ":"), (0.0, "-"), (0.05, ":")):
        model = nominal.perturbed(u)
        ax.plot(q * DEG, [holding_pressure(x, model) for x in q], "k" + style, lw=1.2,
                label="holding ΔP" + (f", δ {u:+.0%}" if u else ", Table 3"))
    for i, (limit, (lo, hi)) in enumerate(sorted(st.bands.items(), reverse=True)):
        ax.axvspan(lo * DEG, hi * DEG, color=f"C{i + 2}", alpha=0.15,
                   label=f"held within ±{limit:g} kPa")
        ax.axhline(limit, color=f"C{i + 2}", lw=0.8)
        ax.axhline(-limit, color=f"C{i + 2}", lw=0.8)
    for j, (name, (lo, hi)) in enumerate(reference_ranges().items()):
        y = -1100 + 60 * j
        ax.plot([lo * DEG, hi * DEG], [y, y], lw=4, color=f"C{j % 2}",
                alpha=1.0 if name.startswith("feasible") else 0.5)
        ax.text(hi * DEG + 2, y, name, va="center", fontsize=8)
    ax.set_xlabel("q [deg]")
    ax.set_ylabel("ΔP to hold the arm still [kPa]")
    ax.set_title("The feasible workspace: where gravity can be held within the valves' limit; "
                 "bars: the references' ranges")
    ax.legend(fontsize=8, loc="upper right")
    return fig


def _laws_figure(st: Result) -> Figure:
    fig = Figure(figsize=(13.0, 7.0), dpi=100, layout="constrained")
    ax = fig.subplots(2, 2, sharex=True)
    levels = st.levels()
    laws = list(dict.fromkeys(law for level in levels for law in st.laws(level)))
    width = 0.8 / len(laws)
    for col, profile in enumerate(PROFILES):
        for i, law in enumerate(laws):
            x = np.arange(len(levels)) + (i - (len(laws) - 1) / 2) * width
            found = [st.get(level, "feasible", profile, law) for level in levels]
            for row, name in enumerate(("rms_error", "total_variation")):
                y = [getattr(s, name) if s is not None and s.finite else np.nan for s in found]
                ax[row, col].bar(x, np.maximum(y, 1e-9), width, color=f"C{i}", label=law)
        ax[0, col].set_title(f"feasible {profile}")
        ax[0, col].set_ylabel("RMS e [rad]")
        ax[1, col].set_ylabel("TV of ΔP [kPa/s]")
        for row in range(2):
            ax[row, col].set_yscale("log")
            ax[row, col].set_xticks(range(len(levels)), levels)
            ax[row, col].grid(True, axis="y", alpha=0.3)
    ax[0, 0].axhline(LOST, color="k", ls=":", lw=1)
    ax[0, 1].axhline(LOST, color="k", ls=":", lw=1)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("Every law on every rig level (feasible scenarios): tracking and chattering",
                 fontsize=13)
    return fig


def _windup_figure(st: Result) -> Figure | None:
    if not st.traces:
        return None
    fig = Figure(figsize=(13.0, 7.5), dpi=100, layout="constrained")
    ax = fig.subplots(3, 1, sharex=True)
    limit = RIG_LEVELS[TRACE_LEVEL].get("delta_p_limit", 0.0)
    for i, (law, run) in enumerate(st.traces.items()):
        t = np.asarray(run.t)
        w = t < 40.0
        b = preset("paper").b
        ax[0].plot(t[w], np.abs(run.q - run.q_d)[w].clip(1e-9), color=f"C{i}", lw=0.8, label=law)
        ax[1].plot(t[w], np.asarray(run.delta_p)[w], color=f"C{i}", lw=0.6, label=law)
        ax[2].plot(t[w], np.asarray(run.integral)[w] / b, color=f"C{i}", lw=0.8, label=law)
    ax[0].set_yscale("log")
    ax[0].set_ylabel("|e| [rad]")
    ax[1].axhline(limit, color="k", ls=":", lw=1)
    ax[1].axhline(-limit, color="k", ls=":", lw=1)
    ax[1].set_ylabel("ΔP command [kPa]")
    ax[2].set_ylabel("z / b [kPa]")
    ax[2].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize=8, ncol=len(st.traces))
    fig.suptitle(f"Feasible steps at level `{TRACE_LEVEL}`: saturation, windup and recovery",
                 fontsize=13)
    return fig


def draw(st: Result) -> dict[str, Figure]:
    """The section's figures by file stem (a figure without data is left out)."""
    drawn = {"rig_workspace": _workspace_figure(st), "rig_laws": _laws_figure(st),
             "rig_windup": _windup_figure(st)}
    return {name: fig for name, fig in drawn.items() if fig is not None}


def figures(st: Result, folder: Path) -> list[str]:
    """Write :func:`draw` as PNG files into ``folder``; their file names, in order."""
    out = []
    for name, fig in draw(st).items():
        fig.savefig(Path(folder) / f"{name}.png", dpi=100)
        out.append(f"{name}.png")
    return out
