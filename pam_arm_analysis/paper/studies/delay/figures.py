"""The figure of the delay study: error and chattering against the delay, and the sines at
the table's longest delay. No ROS here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pam_arm_analysis.formatting import LABEL, fmt
from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.paper.studies.delay.study import Result
from pam_arm_common.names import PAPER_LAWS, PROFILES, run_name

__all__ = ["draw", "figures"]


def _error_panel(a, st: Result) -> None:
    """The boundary search: RMS e against the delay, with each law's boundary."""
    for i, law in enumerate(PAPER_LAWS):
        pts = [p for p in st.scan[law] if p.delay_ms > 0]
        d = [p.delay_ms for p in pts]
        a.semilogy(d, [p.rms_error if p.finite else np.nan for p in pts], "o-", ms=3,
                   color=f"C{i}", label=LABEL[law])
        if st.boundary[law] is not None:
            a.axvline(st.boundary[law], color=f"C{i}", ls="--", lw=1,
                      label=f"{LABEL[law]} stops at {st.boundary[law]} ms")
    a.axhline(st.threshold, color="k", ls=":", lw=1, label=f"{fmt(st.threshold)} rad")
    a.set_xlabel("delay [ms]")
    a.set_ylabel(f"RMS e, t ≥ {SETTLE:g} s [rad]")
    a.set_title("tracking error against the delay (the boundary search)")
    a.legend(fontsize=8)


def _chattering_panel(b, st: Result) -> None:
    """The table's total variation of ΔP against the delay, both profiles."""
    for i, law in enumerate(PAPER_LAWS):
        for profile, style in zip(PROFILES, ("o-", "s--")):
            pts = [st.point(law, profile, d) for d in st.delays_ms]
            b.semilogy([p.delay_ms for p in pts], [p.total_variation for p in pts], style,
                       color=f"C{i}", ms=4, label=f"{LABEL[law]}, {profile}")
    b.set_xlabel("delay [ms]")
    b.set_ylabel("ΔP total variation [kPa/s]")
    b.set_title("chattering of the command")
    b.legend(fontsize=8)


def _trace_panels(c, dpl, st: Result) -> None:
    """The sines at the table's longest delay: |e|, and ΔP commanded vs applied."""
    longest = max(st.delays_ms)
    for i, law in enumerate(PAPER_LAWS):
        run = st.traces.get(f"{run_name(law, 'sines')}_{longest}ms")
        if run is None:
            continue
        t = np.asarray(run.t)
        c.semilogy(t, np.maximum(np.abs(run.e), 1e-12), color=f"C{i}", lw=0.6,
                   label=f"{LABEL[law]}, {longest} ms")
        w = slice(int(np.searchsorted(t, 50.0)), int(np.searchsorted(t, 50.2)))
        dpl.plot(t[w], np.asarray(run.delta_p)[w], color=f"C{i}", lw=1.0,
                 label=f"{LABEL[law]} command")
        dpl.plot(t[w], np.asarray(run.applied)[w], color=f"C{i}", lw=1.0, ls=":",
                 label=f"{LABEL[law]} applied ({longest} ms later)")
    c.set_ylim(1e-8, 3.0)
    c.set_xlabel("t [s]")
    c.set_ylabel("|e| [rad]")
    c.set_title(f"tracking error with a {longest} ms delay")
    c.legend(fontsize=8)
    dpl.set_xlabel("t [s]")
    dpl.set_ylabel("ΔP [kPa]")
    dpl.set_title(f"ΔP with a {longest} ms delay, zoom on 50-50.2 s")
    dpl.legend(fontsize=8)


def draw(st: Result) -> Figure:
    """The delay figure: error (top left) and chattering (top right) against the delay, and
    the sines at the longest delay of the table (bottom).
    """
    fig = Figure(figsize=(13.0, 8.0), dpi=100, layout="constrained")
    ax = fig.subplots(2, 2)
    fig.suptitle("A transport delay on ΔP: CSMC vs STA (sines unless said)", fontsize=13)
    _error_panel(ax[0, 0], st)
    _chattering_panel(ax[0, 1], st)
    _trace_panels(ax[1, 0], ax[1, 1], st)
    for axis in fig.axes:
        axis.grid(True, alpha=0.3)
    return fig


def figures(st: Result, folder: Path) -> list[str]:
    """Write :func:`draw` as ``delay_study.png`` into ``folder``; its file name, in a list."""
    path = Path(folder) / "delay_study.png"
    draw(st).savefig(path, dpi=100)
    return [path.name]
