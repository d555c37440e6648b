"""A transport delay on the ΔP link, against the two laws (issue 5, item 3). No ROS here.

The plant applies each ΔP ``command_delay`` later (a whole number of steps, zeros at the
start: :meth:`pam_arm_sim.plant.Plant.step`), as a real link between a controller and its rig
would. Everything here is :func:`pam_arm_analysis.loop.simulate.simulate` on the paper's scenarios with
that one parameter changed, measured by :mod:`pam_arm_analysis.loop.metrics`:

* **table**: for delays of 0, 1, 2, 5 and 10 ms, CSMC and STA on the sines (eq. 32, 100 s)
  and the steps (60 s): the tracking error and the chattering of the command;
* **boundary**: where each law stops tracking, on the sines.

Definitions, and why
--------------------
* **Tracking error**: on the sines, the RMS of e over t ≥ 10 s (the reaching phase from
  q0 = 1 rad excluded, as in :func:`pam_arm_analysis.loop.metrics.compute`); on the steps, the RMS of e
  over the last 10 s of each level (0-20 s and 20-60 s), i.e. how well each level is held
  once reached, plus the overshoot after the 100° step.
* **Chattering**: the total variation of ΔP per second and the RMS of ΔP above 10 Hz
  (:mod:`pam_arm_analysis.loop.metrics`), on the controller's command.
* **Stops tracking**: on the sines, an RMS error (t ≥ 10 s) above :data:`LOST` = 0.05 rad
  (2.9°, about 8 % of the reference's own RMS swing of 0.61 rad), or a state that is not
  finite. The undelayed laws are two (CSMC, 0.48 mrad) and four (STA, 2.4 µrad) decades
  below it; a loop that has lost the arm is at 0.5-2 rad. The boundary is the smallest delay
  that fails, searched on a grid of 10 ms from 10 ms up to ``limit`` and then step by step
  (1 ms) inside the first 10 ms interval that fails. No bisection: the error need not grow
  monotonically with the delay (for the CSMC it does not, past its boundary).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.formatting import LABEL, Progress, fmt, quiet, table
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import Run, simulate
from pam_arm_analysis.paper.study import parameter
from pam_arm_common.names import CONTROLLER_NODE, PAPER_LAWS, PROFILES, run_name

__all__ = ["DELAYS_MS", "LOST", "SETTLE", "Point", "DelayStudy", "scenario", "measure",
           "study", "tracking_window", "boundary_sentence", "markdown", "draw", "figure"]

#: Delays of the table [ms] (issue 5).
DELAYS_MS = (0, 1, 2, 5, 10)
#: RMS tracking error on the sines [rad] above which a law has stopped tracking.
LOST = 0.05


def scenario(law: str, profile: str, delay_ms: int) -> Scenario:
    """The paper's ``law``/``profile`` run with ΔP applied ``delay_ms`` milliseconds late."""
    if not (isinstance(delay_ms, int) and delay_ms >= 0):
        raise ValueError(f"delay_ms = {delay_ms!r}: must be an integer >= 0")
    return Scenario.paper(law, profile, command_delay=delay_ms / 1000.0)


@dataclass(frozen=True)
class Point:
    """The figures of one run (units in the names' docs)."""

    law: str
    profile: str
    delay_ms: int
    rms_error: float  #: [rad]: sines over t ≥ 10 s; steps over the last 10 s of each level
    max_error: float  #: [rad] over the same samples
    total_variation: float  #: chattering index of ΔP [kPa/s]
    high_frequency_rms: float  #: RMS of ΔP above 10 Hz [kPa]
    overshoot_percent: float  #: steps: after the 100° step [%]; NaN on the sines
    finite: bool  #: whether the state stayed finite

    def lost(self, threshold: float = LOST) -> bool:
        """Whether the law has stopped tracking (see the module docstring)."""
        return (not self.finite) or not (self.rms_error <= threshold)


def tracking_window(run: Run, profile: str) -> np.ndarray:
    """The samples over which tracking is measured: t ≥ SETTLE on the sines, the last
    SETTLE seconds of each level on the steps (how well a level is held once reached)."""
    t = np.asarray(run.t)
    if profile == "sines":
        return t >= SETTLE
    starts = metrics.detect_steps(t, run.q_d)
    ends = list(starts) + [float(t[-1] + run.dt)]
    mask = np.zeros(len(t), bool)
    for end in ends:
        mask |= (t >= end - SETTLE) & (t < end)
    return mask


def measure(run: Run, profile: str, delay_ms: int) -> Point:
    """The :class:`Point` of a run of ``profile`` made with ``delay_ms``."""
    law = str(parameter(run, CONTROLLER_NODE, "law", "?"))
    finite = bool(np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.delta_p)))
    if not finite:
        nan = math.nan
        return Point(law, profile, delay_ms, nan, nan, nan, nan, nan, False)
    e = np.abs(np.asarray(run.e)[tracking_window(run, profile)])
    m = metrics.compute(run, settle=SETTLE)
    overshoot = math.nan
    if profile == "steps":
        later = [s for s in m.steps if s.time > 0.0 and not math.isnan(s.overshoot)]
        overshoot = later[0].overshoot_percent if later else math.nan
    return Point(law, profile, delay_ms, float(np.sqrt(np.mean(e * e))), float(e.max()),
                 m.total_variation, m.high_frequency_rms, overshoot, True)


@dataclass
class DelayStudy:
    """Everything the report's delay section states."""

    points: list  #: the table: one Point per law, profile and delay of ``delays_ms``
    scan: dict  #: law → the sines Points of the boundary search, by delay
    boundary: dict  #: law → smallest delay [ms] that stops tracking; None if none ≤ limit
    delays_ms: tuple
    threshold: float  #: LOST [rad]
    limit_ms: int  #: the search went up to this delay
    wall_time: float  #: [s]
    traces: dict = field(default_factory=dict, repr=False)  #: name → Run for the figure

    def point(self, law: str, profile: str, delay_ms: int) -> Point:
        return next(p for p in self.points
                    if (p.law, p.profile, p.delay_ms) == (law, profile, delay_ms))

    def to_dict(self) -> dict:
        """JSON-ready (NaN stays NaN: the report's writer turns it into null)."""
        return {
            "delays_ms": list(self.delays_ms), "threshold": self.threshold,
            "limit_ms": self.limit_ms, "wall_time": self.wall_time,
            "boundary_ms": dict(self.boundary),
            "points": [asdict(p) for p in self.points],
            "scan": {law: [asdict(p) for p in pts] for law, pts in self.scan.items()},
            "units": {"rms_error": "rad", "max_error": "rad", "total_variation": "kPa/s",
                      "high_frequency_rms": "kPa", "overshoot_percent": "%", "delay_ms": "ms"},
        }


def study(delays_ms: tuple = DELAYS_MS, threshold: float = LOST, limit_ms: int = 500,
          coarse_ms: int = 10, progress: Progress | None = None,
          given: dict | None = None) -> DelayStudy:
    """Run the table and the boundary search (see the module docstring).

    Parameters
    ----------
    delays_ms : tuple of int
        Delays of the table [ms].
    threshold : float
        RMS error on the sines above which a law has stopped tracking [rad].
    limit_ms : int
        Search the boundary up to this delay [ms].
    coarse_ms : int
        Step of the first search grid [ms]; the second grid has the plant's step (1 ms).
    progress : callable taking a str, optional
        Told what has been run.
    given : dict of str to Run, optional
        Undelayed runs already made, by :attr:`Scenario.name` (e.g. ``csmc_sines``): used
        for delay 0 instead of simulating them again (they are the same runs).
    """
    progress = progress or quiet
    if not (isinstance(threshold, (int, float)) and threshold > 0):
        raise ValueError(f"threshold = {threshold!r}: must be a number > 0")
    if not (isinstance(coarse_ms, int) and coarse_ms >= 1 and isinstance(limit_ms, int)
            and limit_ms >= coarse_ms):
        raise ValueError(f"coarse_ms = {coarse_ms!r}, limit_ms = {limit_ms!r}: must be "
                         "integers with 1 <= coarse_ms <= limit_ms")
    start = time.perf_counter()
    runs = _Runs(given or {}, keep={(law, "sines", max(delays_ms)) for law in PAPER_LAWS})
    table_points = []
    for profile in PROFILES:
        for law in PAPER_LAWS:
            for d in delays_ms:
                table_points.append(runs.point(law, profile, d))
        progress(f"delay study: {profile} at {', '.join(map(str, delays_ms))} ms done")
    scan: dict[str, list] = {}
    boundary: dict[str, int | None] = {}
    for law in PAPER_LAWS:
        found = boundary[law] = _boundary(runs, law, threshold, limit_ms, coarse_ms)
        scan[law] = runs.scanned(law)
        progress(f"delay study: {law} stops tracking at "
                 + (f"{found} ms" if found is not None else f"no delay up to {limit_ms} ms"))
    return DelayStudy(points=table_points, scan=scan, boundary=boundary,
                      delays_ms=tuple(delays_ms), threshold=threshold, limit_ms=limit_ms,
                      wall_time=time.perf_counter() - start, traces=runs.traces)


class _Runs:
    """The study's runs, each simulated (or taken from ``given``) and measured once."""

    def __init__(self, given: dict, keep: set):
        self.given, self.keep = given, keep  #: keep: the (law, profile, delay) to trace
        self.measured: dict[tuple, Point] = {}
        self.traces: dict[str, Run] = {}  #: name → Run, of ``keep``

    def point(self, law: str, profile: str, delay_ms: int) -> Point:
        key = (law, profile, delay_ms)
        if key not in self.measured:
            name = run_name(law, profile)
            if delay_ms == 0 and name in self.given:
                run = self.given[name]
            else:
                with np.errstate(all="ignore"):
                    run = simulate(scenario(law, profile, delay_ms))
            self.measured[key] = measure(run, profile, delay_ms)
            if key in self.keep:
                self.traces[f"{name}_{delay_ms}ms"] = run
        return self.measured[key]

    def scanned(self, law: str) -> list[Point]:
        """Every sines Point of ``law`` measured so far, by delay."""
        return sorted((p for (lw, pr, _), p in self.measured.items()
                       if lw == law and pr == "sines"), key=lambda p: p.delay_ms)


def _boundary(runs: _Runs, law: str, threshold: float, limit_ms: int,
              coarse_ms: int) -> int | None:
    """The smallest delay [ms] at which ``law`` loses the sines: every ``coarse_ms`` up to
    ``limit_ms``, then every 1 ms inside the first interval that fails (no bisection: the
    error need not grow monotonically with the delay). None if none up to ``limit_ms``."""
    last_ok = 0
    for d in range(coarse_ms, limit_ms + 1, coarse_ms):
        if runs.point(law, "sines", d).lost(threshold):
            return next(fine for fine in range(last_ok + 1, d + 1)
                        if runs.point(law, "sines", fine).lost(threshold))
        last_ok = d
    return None


# -- the report's section --------------------------------------------------------------------


def boundary_sentence(st: DelayStudy, law: str) -> str:
    """Where ``law`` stops tracking, in words, with the errors on both sides."""
    b = st.boundary[law]
    label = LABEL[law]
    if b is None:
        worst = max(p.rms_error for p in st.scan[law])
        return (f"{label} tracks at every delay tried up to {st.limit_ms} ms (worst RMS e "
                f"{fmt(worst * 1e3)} mrad)")
    by_delay = {p.delay_ms: p for p in st.scan[law]}
    before, at = by_delay[b - 1], by_delay[b]
    return (f"{label} stops tracking at a delay of {b} ms: RMS e {fmt(before.rms_error * 1e3)} "
            f"mrad at {b - 1} ms, {fmt(at.rms_error * 1e3)} mrad at {b} ms")


def _trend(st: DelayStudy, law: str) -> str:
    """How the sines' error and chattering of ``law`` change from the shortest to the
    longest delay of the table, in numbers."""
    lo, hi = min(st.delays_ms), max(st.delays_ms)
    a, b = st.point(law, "sines", lo), st.point(law, "sines", hi)
    return (f"{LABEL[law]} from {lo} to {hi} ms: RMS e {fmt(a.rms_error * 1e3)} → "
            f"{fmt(b.rms_error * 1e3)} mrad (×{fmt(b.rms_error / a.rms_error)}), ΔP total "
            f"variation {fmt(a.total_variation)} → {fmt(b.total_variation)} kPa/s.")


def _tables(st: DelayStudy) -> list[str]:
    """The table of the section: sines, then steps, every law and delay."""
    rows_sines, rows_steps = [], []
    for law in PAPER_LAWS:
        for d in st.delays_ms:
            p, q = st.point(law, "sines", d), st.point(law, "steps", d)
            rows_sines.append([LABEL[law], f"{d}", fmt(p.rms_error * 1e3), fmt(p.max_error * 1e3),
                               fmt(p.total_variation), fmt(p.high_frequency_rms)])
            rows_steps.append([LABEL[law], f"{d}", fmt(q.rms_error * 1e3), fmt(q.max_error * 1e3),
                               fmt(q.overshoot_percent), fmt(q.total_variation),
                               fmt(q.high_frequency_rms)])
    return [
        "Sines (eq. 32, 100 s):",
        "",
        *table(["law", "delay [ms]", "RMS e [mrad]", "max e [mrad]",
                "ΔP total variation [kPa/s]", "ΔP RMS > 10 Hz [kPa]"], rows_sines),
        "",
        "Steps (60 s):",
        "",
        *table(["law", "delay [ms]", "RMS e, held levels [mrad]", "max e [mrad]",
                "overshoot at the 100° step [%]", "ΔP total variation [kPa/s]",
                "ΔP RMS > 10 Hz [kPa]"], rows_steps),
    ]


def markdown(st: DelayStudy, picture: str | None = None) -> list[str]:
    """The report's section on the delay, as lines of Markdown."""
    lines = [
        "## A transport delay on the ΔP link",
        "",
        "The plant applies each ΔP a whole number of 1 ms steps late (plant parameter "
        "`command_delay`, zeros at the start), as a link between controller and rig would; "
        "`pam_arm_analysis.paper.studies.delay_study`, everything else as in the paper's runs. Tracking error: "
        f"RMS and max |e| over t ≥ {SETTLE:g} s on the sines, over the last {SETTLE:g} s of "
        "each level on the steps. Chattering: total variation of the command ΔP per second, "
        "and its RMS above 10 Hz.",
        "",
        *_tables(st),
        "",
        f"**Where each law stops tracking** (sines; stops = RMS e over t ≥ {SETTLE:g} s above "
        f"{fmt(st.threshold)} rad ({fmt(math.degrees(st.threshold))}°) or a state that is not "
        f"finite; searched every 10 ms up to {st.limit_ms} ms, then every 1 ms in the first "
        "interval that fails): "
        + "; ".join(boundary_sentence(st, law) for law in PAPER_LAWS) + ".",
        "",
        " ".join(_trend(st, law) for law in PAPER_LAWS) + " The relay of the CSMC switches a "
        "delay after s crosses 0, so it rides a limit cycle that widens with the delay (fewer, "
        "equally large flips per second: less total variation, more error); the STA's "
        "command is continuous and its error stays small much longer. ",
        f"Computed in {st.wall_time:.0f} s.",
        "",
    ]
    if picture:
        lines += [f"![delay study]({picture})", ""]
    return lines


def _error_panel(a, st: DelayStudy) -> None:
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


def _chattering_panel(b, st: DelayStudy) -> None:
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


def _trace_panels(c, dpl, st: DelayStudy) -> None:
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


def draw(st: DelayStudy) -> Figure:
    """The delay figure: error (top left) and chattering (top right) against the delay, and
    the sines at the longest delay of the table (bottom)."""
    fig = Figure(figsize=(13.0, 8.0), dpi=100, layout="constrained")
    ax = fig.subplots(2, 2)
    fig.suptitle("A transport delay on ΔP: CSMC vs STA (sines unless said)", fontsize=13)
    _error_panel(ax[0, 0], st)
    _chattering_panel(ax[0, 1], st)
    _trace_panels(ax[1, 0], ax[1, 1], st)
    for axis in fig.axes:
        axis.grid(True, alpha=0.3)
    return fig


def figure(st: DelayStudy, folder: Path) -> Path:
    """Write :func:`draw` as ``delay_study.png`` into ``folder``."""
    path = Path(folder) / "delay_study.png"
    draw(st).savefig(path, dpi=100)
    return path
