"""The paper reproduced: its four scenarios, every claim checked, figures like its Figs. 4-24.
No ROS here.

:func:`reproduce` runs CSMC and STA on the sines (eq. 32, 100 s) and the steps (60 s) of
section 4 — or takes runs already made (e.g. read back from bags) — plus a few runs that test
the paper's side remarks (k = 2, the λ that eq. 30 really asks for) and a Monte Carlo study,
and writes a folder with ``report.md``, ``metrics.json`` and PNG figures. Every number in
the report comes from :mod:`pam_arm_analysis.loop.metrics`; every verdict is decided from
those numbers by a rule written beside it, so a change in the numerics changes the verdicts
with it.

The parts: the runs and their measurements (:mod:`pam_arm_analysis.paper.study`), the
claims (:mod:`pam_arm_analysis.paper.claims`), the figures
(:mod:`pam_arm_analysis.paper.figures`) and the side studies
(:mod:`pam_arm_analysis.paper.studies`: delay, robustness maps, rig), each a
:class:`~pam_arm_analysis.paper.sections.Section`; this module writes them out, the report
one function per part (:data:`PARTS`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from itertools import chain
from pathlib import Path

import numpy as np

from pam_arm_analysis.formatting import LABEL, Progress, fmt, quiet, table
from pam_arm_analysis.loop.metrics import Metrics
from pam_arm_analysis.loop.simulate import Run
from pam_arm_analysis.paper.claims import Claim, claims
from pam_arm_analysis.paper.figures import figures
from pam_arm_analysis.paper.sections import STUDIES, Section
from pam_arm_analysis.paper.study import (
    MONTE_CARLO_RUNS,
    STA_BOUND,
    Study,
    eq30,
    paper_sta,
    parameter,
    segment,
    study,
)
from pam_arm_common.names import CONTROLLER_NODE, PLANT_NODE

__all__ = ["reproduce", "markdown"]


@dataclass
class Contents:
    """What the report states: the study, its claims, the figures and the side studies."""

    study: Study
    claims: list[Claim]  #: in the report's order
    pictures: list[Path]  #: the figures' files, in order; empty if not drawn
    wall_time: float  #: [s] to make all of it
    #: (section, its result, its figure files) of each side study, in the report's order
    studies: list = field(default_factory=list)


def _title(c: Contents) -> list[str]:
    return [
        "# The paper reproduced",
        "",
        "\"Second Order Sliding Mode Controller Design for Pneumatic Artificial Muscle\" (Khames "
        "and Al-Jodah, Journal of Engineering, 2018), "
        "section 4, rerun with the project's own model (eq. 14-15 with Table 3, corrected as "
        "`docs/paper.md` says), laws (eq. 23-26, 29) and references (eq. 32, steps). Written "
        f"by `pam_arm_analysis.paper.report.reproduce` in {c.wall_time:.0f} s.",
        "",
    ]


def _settings(c: Contents) -> list[str]:
    run = c.study.runs["csmc_sines"]

    def sim(name: str, default):
        return parameter(run, PLANT_NODE, name, default)

    def ctl(name: str, default):
        return parameter(run, CONTROLLER_NODE, name, default)

    m = c.study.metrics["csmc_sines"]
    return [
        "## Settings",
        "",
        f"- plant: model `{sim('model', 'paper')}` (Table 3), uncertainty "
        f"{sim('uncertainty', 0.05)} (every δ_i × 1.05), dt = {sim('dt', 0.001)} s, "
        f"q0 = {sim('initial_position', 1.0)} rad, q̇0 = {sim('initial_velocity', 0.0)}, "
        f"no ΔP limit (delta_p_limit = {sim('delta_p_limit', 0.0)})",
        f"- controller: surface slope λ = {ctl('surface_slope', 1.0)} (eq. 19; not given "
        f"by the paper), CSMC k = {ctl('csmc.gain', 1.0)}, STA λ = {ctl('sta.gain', 2.0)}, "
        f"W = {ctl('sta.integral_gain', 1.0)}, ρ = {ctl('sta.exponent', 0.5)}; the "
        "controller cancels the nominal f0",
        "- metrics (`pam_arm_analysis/loop/metrics.py`): tracking over t ≥ "
        f"{m.settle:g} s; chattering index = total variation of ΔP per second over the whole "
        "run, and the RMS of ΔP above "
        f"{m.cutoff:g} Hz; reaching = first |s| ≤ {m.s_threshold:g} rad/s after a step, "
        f"settled = from then on |s| ≤ {m.s_threshold:g} until the next step; |e| settled = "
        f"≤ {m.e_tolerance:g} rad",
        "- sources: " + ", ".join(f"{n} {src}" for n, src in c.study.sources.items()),
        "",
    ]


def _metrics_row(name: str, m: Metrics) -> list[str]:
    steps = "; ".join(
        f"{fmt(s.time)} s: {fmt(s.reaching_time)} / {fmt(s.surface_settling_time)}"
        for s in m.steps)
    overshoot = "; ".join(fmt(s.overshoot_percent) for s in m.steps
                          if not math.isnan(s.overshoot))
    return [name, fmt(m.rms_error * 1e3), fmt(m.max_error * 1e3), fmt(m.total_variation),
            fmt(m.high_frequency_rms), fmt(m.peak_delta_p), fmt(m.over_p0), steps,
            overshoot or "—"]


def _metrics(c: Contents) -> list[str]:
    return [
        "## Metrics",
        "",
        "Reaching / settled: seconds after each segment's start (the run's start, then each "
        "step) until |s| first falls below the threshold / stays below it. Overshoot in % of "
        "the move, per segment with a constant reference.",
        "",
        *table(["run", "RMS e [mrad]", "max e [mrad]", "ΔP total variation [kPa/s]",
                "ΔP RMS > cut-off [kPa]", "peak \\|ΔP\\| [kPa]", "\\|ΔP\\| > P0 [s]",
                "reaching / settled [s]", "overshoot [%]"],
               [_metrics_row(name, m) for name, m in c.study.metrics.items()]),
        "",
    ]


def _claims(c: Contents) -> list[str]:
    holds = sum(row.verdict == "holds" for row in c.claims)
    return [
        f"## Claims of the paper ({holds} of {len(c.claims)} hold)",
        "",
        *table(["where", "the paper says", "we measure", "verdict", "why"],
               [[r.where, r.claim, r.ours, f"**{r.verdict}**", r.why] for r in c.claims]),
        "",
    ]


def _monte_carlo(c: Contents) -> list[str]:
    mc = c.study.monte_carlo
    if not mc:
        return []
    rows = []
    for law, batch in mc.items():
        s = batch["summary"]
        for key, unit, scale in (("rms_error", "mrad", 1e3), ("max_error", "mrad", 1e3),
                                 ("total_variation", "kPa/s", 1.0),
                                 ("peak_delta_p", "kPa", 1.0), ("over_p0", "s", 1.0)):
            rows.append([LABEL[law], f"{key} [{unit}]", fmt(s[key]["median"] * scale),
                         fmt(s[key]["p95"] * scale), fmt(s[key]["max"] * scale)])
    mc0 = mc["csmc"]
    return [
        "## Monte Carlo",
        "",
        f"The sines for {mc0['duration']:g} s, {mc0['runs']} runs per law with "
        f"`simulate_batch`: each of the eight δ_i of the true plant drawn independently "
        f"and uniformly within ±{100 * mc0['uncertainty']:g} % of Table 3 (seed "
        f"{mc0['seed']}); the controller cancels the nominal f0. Wall time: "
        + ", ".join(f"{LABEL[k]} {v['wall_time']:.1f} s" for k, v in mc.items()) + ".",
        "",
        *table(["law", "metric", "median", "p95", "max"], rows),
        "",
    ]


def _eq30_anyway(c: Contents) -> list[str]:
    st, cond = c.study, eq30()
    return [
        "## Eq. 30 and what the loop does anyway",
        "",
        f"With Φ = 0.5, Γm = 0.9, ΓM = 1.1, W = 1 the printed condition asks for λ² ≥ "
        f"{cond.lambda_squared_min:.4f} (λ ≥ {cond.lambda_min:.4f}); the paper computes 3.6885 "
        "and picks λ = 2, which breaks it. `sta_conditions` says: "
        f"{cond.explain(paper_sta())}.",
        "The conditions are sufficient, not necessary, and Φ itself is a guess: here φ = "
        "dΔf/dt (eq. 31) is measured along the runs "
        "(`metrics.disturbance`, within a column of Table 3; where q̇ changes sign Δf also jumps "
        "by up to "
        f"{fmt(max(d['jump'] for d in st.disturbance.values()))} rad/s², a small discontinuity "
        "that the Lipschitz assumption of the STA does not cover):",
        "",
        *table(["run", "max \\|Δf\\| [rad/s²]", "max \\|dΔf/dt\\| [rad/s³]",
                "largest jump of Δf at q̇ = 0 [rad/s²]"],
               [[n, fmt(d["max_abs"]), fmt(d["phi"]), fmt(d["jump"])]
                for n, d in st.disturbance.items()]),
        "",
        *_eq30_bound(st),
    ]


def _eq30_bound(st: Study) -> list[str]:
    """The STA with the λ that eq. 30 asks for, beside λ = 2 (when the extra runs are in)."""
    if STA_BOUND[1] not in st.metrics:
        return []
    a, b = st.metrics["sta_steps"], st.metrics[STA_BOUND[1]]
    a1, b1 = segment(a, 20.0), segment(b, 20.0)
    return [
        f"With λ = 2 the loop converges anyway. With λ = {fmt(st.eq30_gain)}, which meets "
        f"the bound, s after the 100° step first reaches zero at {fmt(b1.reaching_time)} s "
        f"(λ = 2: {fmt(a1.reaching_time)} s), overshoots to {fmt(b1.surface_overshoot)} rad/s "
        f"({fmt(a1.surface_overshoot)}) and is at zero for good from "
        f"{fmt(b1.surface_settling_time)} s ({fmt(a1.surface_settling_time)}); the price is a "
        f"busier command: total variation {fmt(b.total_variation)} kPa/s on the steps "
        f"({fmt(a.total_variation)}) and {fmt(st.metrics[STA_BOUND[0]].total_variation)} on "
        f"the sines ({fmt(st.metrics['sta_sines'].total_variation)}). See `extra_gains.png`.",
        "",
    ]


def _departures(c: Contents) -> list[str]:
    largest = max(d["max_abs"] for d in c.study.disturbance.values())
    return [
        "## Departures from the printed paper",
        "",
        "- As in docs/paper.md: δ6 with b3b + b3t; eq. 9 as P_b = P0b − ΔP; Table 3 computed "
        "with I = 1/6 kg·m² (preset `paper` is Table 3 as printed; preset `physical` derives "
        "δ with I = 1.667, every δ and b × 0.775); the surface slope λ of eq. 19 and the STA "
        "gain λ of eq. 29 are two gains; the STA replaces u_sw in eq. 23; q̇ = 0 takes the "
        "\"q̇ < 0\" column.",
        "- Further slips in eq. 14 that Table 3 shares (so the project, following Table 3, "
        "keeps them): substituting eq. 10-11 into eq. 13 and eq. 1 gives δ1 = "
        "−r⁴(k1b + k1t)/(ml² + I) = −6.29e−6 (printed r³: −1.2581e−4, 1/r = 20× larger, "
        "unlike δ4's r⁴); the k1 term of δ3 is (3π²r⁴/4)(k1b + k1t), not (3πr⁴/2)(k1b − k1t) "
        "(δ3 = −0.033611 instead of −0.033576); and δ8's k1 and k2 terms carry π³/8 and π²/4, "
        "not π/8 and π/4 (δ8 = ±0.014724 instead of ±0.015115). The effect on q̈ is below "
        "3e−3 rad/s² in the arm's range, well inside the 5 % uncertainty (|Δf| up to "
        f"{fmt(largest)} rad/s² here).",
        "",
    ]


def _figures(c: Contents) -> list[str]:
    return [
        "## Figures",
        "",
        "CSMC on the left, STA on the right, same vertical scale. Zooms show 0.2 s so that "
        "single relay flips (1 ms steps) are visible.",
        "",
        *[f"![{p.stem}]({p.name})\n" for p in c.pictures],
    ]


def _side_studies(c: Contents) -> list[str]:
    return [line for section, result, pictures in c.studies
            for line in section.markdown(result, pictures)]


#: The report's parts in order: each takes the Contents and returns its Markdown lines
#: (none where the study lacks what the part states).
PARTS: tuple[Callable[[Contents], list[str]], ...] = (
    _title, _settings, _metrics, _claims, _monte_carlo, _eq30_anyway, _departures, _figures,
    _side_studies,
)


def markdown(c: Contents) -> str:
    """The text of ``report.md``: the parts of :data:`PARTS`, one after the other."""
    return "\n".join(chain.from_iterable(part(c) for part in PARTS))


def _clean(value):
    """JSON-ready: arrays to lists, NaN and inf to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def reproduce(output: Path, runs: dict[str, Run] | None = None,
              progress: Progress | None = None, *, monte_carlo_runs: int = MONTE_CARLO_RUNS,
              seed: int = 0, extras: bool = True, draw: bool = True,
              monte_carlo_duration: float | None = None,
              sections: Sequence[Section] = STUDIES) -> Path:
    """Reproduce section 4 of the paper and write the report folder ``output``.

    Parameters
    ----------
    output : pathlib.Path
        Folder to write (created if missing; the report's own files are overwritten):
        ``report.md``, ``metrics.json`` and the PNG figures.
    runs : dict of str to Run, optional
        The paper's runs already made, by :data:`~pam_arm_analysis.paper.study.NAMES` (e.g. read
        back from bags); the missing ones are simulated with ``scenarios.PAPER_SCENARIOS``.
    progress : callable taking a str, optional
        Called with a line of text as the work advances (every 10 % of each run).
    monte_carlo_runs : int
        Runs per law of the Monte Carlo study; 0 skips it.
    seed : int
        Seed of the Monte Carlo draws.
    extras : bool
        Simulate the extra runs (k = 2, the λ of eq. 30).
    draw : bool
        Write the figures.
    monte_carlo_duration : float, optional
        Length of each Monte Carlo run [s]; by default the sines' 100 s.
    sections : sequence of Section
        The side studies, in order, after the paper's parts: by default
        :data:`~pam_arm_analysis.paper.sections.STUDIES` (the delay, the robustness maps, the
        rig); a section made already (:meth:`~pam_arm_analysis.paper.sections.Section.made`)
        is taken as it is.

    Returns
    -------
    pathlib.Path
        ``output / "report.md"``.
    """
    progress = progress or quiet
    start = time.perf_counter()
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    st = study(runs, progress, monte_carlo_runs, seed, extras, monte_carlo_duration)
    found = claims(st)
    pictures = []
    if draw:
        progress("drawing the figures")
        begun = time.perf_counter()
        pictures = figures(st, output)
        progress(f"figures: {len(pictures)} drawn in {time.perf_counter() - begun:.1f} s")
    made = []
    for section in sections:
        begun = time.perf_counter()
        result = section.result if section.result is not None else section.run(st, progress)
        made.append((section, result, section.figures(result, output) if draw else []))
        progress(f"{section.key}: done in {time.perf_counter() - begun:.1f} s")
    contents = Contents(st, found, pictures, wall_time=time.perf_counter() - start,
                        studies=made)
    (output / "metrics.json").write_text(json.dumps(_clean(_document(contents)), indent=2,
                                                    ensure_ascii=False) + "\n")
    report = output / "report.md"
    report.write_text(markdown(contents))
    progress(f"report written to {report} in {contents.wall_time:.0f} s")
    return report


def _document(c: Contents) -> dict:
    """``metrics.json``: every figure the report states, with the runs' parameters."""
    st = c.study
    document = {
        "scenarios": {name: {"source": st.sources[name], "metrics": m.to_dict(),
                             "parameters": st.runs[name].parameters}
                      for name, m in st.metrics.items()},
        "disturbance": st.disturbance,
        "eq30": {**asdict(eq30()), "extra_gain": st.eq30_gain},
        "monte_carlo": {law: {k: v for k, v in mc.items()
                              if k not in ("rms_error", "total_variation")}
                        for law, mc in st.monte_carlo.items()},
        "claims": [asdict(row) for row in c.claims],
        "wall_time": c.wall_time,
    }
    for section, result, _ in c.studies:
        document[section.key] = result.to_dict()
    return document
