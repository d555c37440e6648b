"""The report's section on the rig beyond the paper: the feasible workspace, every law on
every rig level, the Monte Carlo and the verdict, as Markdown. No ROS here.

Every sentence that states a finding is built from the numbers of the study's
:class:`~pam_arm_analysis.paper.studies.rig.study.Result`, so a change in the numerics
changes the text with it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pam_arm_analysis.formatting import DEG, fmt, table
from pam_arm_analysis.loop.metrics import P0
from pam_arm_analysis.loop.scenarios import RIG_CONTROLLER, RIG_LEVELS
from pam_arm_analysis.paper.studies.rig.study import (
    BOUNDARY_LAYER,
    E_TOLERANCE,
    LIPSCHITZ_SCAN,
    MONTE_CARLO_LEVEL,
    Result,
    Score,
    verdict,
)
from pam_arm_analysis.paper.studies.rig.workspace import holding_pressure, reference_ranges
from pam_arm_analysis.paper.studies.tracking import LOST
from pam_arm_common.names import PROFILES
from pam_arm_sim.model import preset

__all__ = ["markdown"]

#: The rig levels in words.
LEVEL_TEXT = {
    "ideal": "ideal (the paper)",
    "limit": f"valves limited to ±{P0:g} kPa",
    "lag": f"{P0:g} kPa and a 20 ms pressure lag",
    "sensors": "that, a 12-bit encoder with noise, q̇ from the differentiator",
}


def _degrees(band: tuple) -> str:
    return f"{fmt(band[0])}–{fmt(band[1])} rad ({band[0] * DEG:.0f}°–{band[1] * DEG:.0f}°)"


def _workspace(st: Result) -> list[str]:
    ranges = reference_ranges()
    inside = {name: [limit for limit, (lo, hi) in st.bands.items() if lo <= r[0] and r[1] <= hi]
              for name, r in ranges.items()}
    rows = [[name, _degrees(r), ", ".join(f"{limit:g}" for limit in inside[name]) or "none"]
            for name, r in ranges.items()]
    hold = abs(holding_pressure(1.0, preset("paper")))
    return [
        "### The feasible workspace",
        "",
        "Holding the arm still at q takes ΔP = −f(q, 0)/b (eq. 14), about 981·cos q kPa. "
        "With every δ within ±5 % of Table 3, the arm can be held within "
        + "; ".join(f"±{limit:g} kPa for q in {_degrees(band)}"
                    for limit, band in st.bands.items())
        + f". The paper's start q0 = 1 rad alone needs {hold:.0f} kPa. The feasible scenarios "
        f"start at rest at π/2, where nothing is needed, and stay inside the {P0:g} kPa band: the "
        "sines of eq. 32 with a smaller amplitude, and steps close to the band's edges so "
        "that reaching them saturates the valves for a while.",
        "",
        *table(["reference (start included)", "q range", "inside the band of [kPa]"], rows),
        "",
    ]


def _cells(s: Score | None) -> list[str]:
    if s is None:
        return ["—"] * 7
    if not s.finite:
        return ["not finite"] + ["—"] * 6
    rec = "—" if math.isnan(s.recovery) else ("never" if math.isinf(s.recovery)
                                              else fmt(s.recovery))
    return [fmt(s.rms_error) + (" (lost)" if s.lost else ""), fmt(s.max_error),
            fmt(s.total_variation), fmt(s.high_frequency_share), fmt(100 * s.saturated),
            fmt(s.windup), rec]


def _tables(st: Result) -> list[str]:
    header = ["level", "law", "RMS e [rad]", "max e [rad]", "TV [kPa/s]", "HF share",
              "saturated [%]", "windup [kPa]", "recovery [s]"]
    lines = []
    for family in ("paper", "feasible"):
        for profile in PROFILES:
            rows = [[level, law, *_cells(st.get(level, family, profile, law))]
                    for level in st.levels() for law in st.laws(level)]
            lines += [f"**{family.capitalize()} {profile}**", "", *table(header, rows), ""]
    return lines


def _monte_carlo(st: Result) -> list[str]:
    if not st.monte_carlo:
        return []
    rows = []
    for (_profile, law), scores in st.monte_carlo.items():
        e = [s.rms_error for s in scores]
        tv = [s.total_variation for s in scores]
        lost = sum(s.lost for s in scores)
        rows.append([law, fmt(float(np.median(e))), fmt(max(e)), fmt(float(np.median(tv))),
                     fmt(max(tv)), fmt(max(s.windup for s in scores)), f"{lost}/{len(scores)}"])
    n = len(next(iter(st.monte_carlo.values())))
    return [
        f"**Monte Carlo** on the feasible sines at level `{MONTE_CARLO_LEVEL}`: {n} draws, "
        "each with every δ drawn within ±5 % and its own noise seed.",
        "",
        *table(["law", "RMS e median", "RMS e worst", "TV median", "TV worst",
                "windup worst [kPa]", "lost"], rows),
        "",
    ]


def _worst_windup(st: Result, level: str, law: str) -> float | None:
    """The largest |z|/b [kPa] of ``law`` in the paper's scenarios at ``level``."""
    found = [st.get(level, "paper", p, law) for p in PROFILES]
    return None if None in found else max(s.windup for s in found)


def _windup(st: Result) -> list[str]:
    """How far each law's integral winds up where the valves saturate for good."""
    parts, past, limits = [], set(), set()
    for level in st.levels():
        limit = RIG_LEVELS[level].get("delta_p_limit", 0.0)
        if not limit:
            continue
        limits.add(f"{limit:g}")
        worst = {law: _worst_windup(st, level, law) for law in st.laws(level)}
        worst = {law: w for law, w in worst.items() if w}
        past |= {law for law, w in worst.items() if w > limit}
        parts.append(f"at `{level}`: " + "; ".join(f"{law} = {fmt(w)}" for law, w in worst.items()))
    if not parts:
        return []
    lost = all(s.lost for k, s in st.scores.items()
               if k[1] == "paper" and RIG_LEVELS[k[0]].get("delta_p_limit"))
    return ["**Windup.** In the paper's scenarios behind a valve limit" +
            (" every law loses the arm, and" if lost else "") +
            " the largest |z|/b [kPa] while the command is saturated is, " + " — ".join(parts) +
            f" (the valves stop at {' and '.join(sorted(limits))} kPa)" +
            (". Past what the valves can give: " + "; ".join(sorted(past)) if past else "") +
            ".", ""]


def _scan(st: Result) -> list[str]:
    if not st.scan:
        return []
    laws = list(dict.fromkeys(key[0] for key in st.scan))
    rows, kept = [], []
    for L in LIPSCHITZ_SCAN:
        found = {law: [st.scan.get((law, L, p)) for p in PROFILES] for law in laws}
        if any(None in f for f in found.values()):
            continue
        rows += [[law, fmt(L), *(x for s in f for x in (
            fmt(s.rms_error) + (" (lost)" if s.lost else ""), fmt(s.total_variation)))]
            for law, f in found.items()]
        if not any(s.lost for f in found.values() for s in f):
            kept.append(L)
    used = RIG_CONTROLLER["sensors"].get("differentiator.lipschitz")
    said = (f"the smallest L that keeps the arm on both with every one of them is "
            f"{fmt(min(kept))} rad/s²" if kept else "no L of the scan keeps the arm on both")
    return [f"**The differentiator's Lipschitz constant L** ({', '.join(laws)}, feasible "
            f"scenarios, level `sensors`): {said} (the level runs L = {fmt(used)}); a larger L "
            "follows faster motion but passes more of the encoder's noise.", "",
            *table(["law", "L [rad/s²]", "sines RMS e", "sines TV", "steps RMS e", "steps TV"],
                   rows), ""]


def _why(st: Result, row: dict) -> str:
    """The reason for a verdict, from the numbers."""
    level, family = row["level"], row["family"]
    if row["law"] is None:
        worst = {p: st.get(level, family, p, row["least_bad"]) for p in PROFILES}
        return ("no law keeps the arm: even the least bad, " + row["least_bad"] + ", has RMS e "
                + ", ".join(f"{fmt(s.rms_error)} rad on the {p}" for p, s in worst.items()))
    best = {p: st.get(level, family, p, row["law"]) for p in PROFILES}
    text = ", ".join(f"RMS e {fmt(s.rms_error)} rad and TV {fmt(s.total_variation)} kPa/s on "
                     f"the {p}" for p, s in best.items())
    if row["runner_up"]:
        other = {p: st.get(level, family, p, row["runner_up"]) for p in PROFILES}
        text += (f"; next is {row['runner_up']} (cost {fmt(row['cost'][row['runner_up']])} "
                 f"against {fmt(row['cost'][row['law']])}: "
                 + ", ".join(f"{fmt(s.rms_error)} rad, {fmt(s.total_variation)} kPa/s"
                             for s in other.values()) + ")")
        wound = [_worst_windup(st, level, law) for law in (row["law"], row["runner_up"])]
        if RIG_LEVELS[level].get("delta_p_limit") and None not in wound and any(wound):
            text += (f"; where the valves saturate for good (the paper's scenarios) its "
                     f"integral winds up to {fmt(wound[0])} kPa, {row['runner_up']}'s to "
                     f"{fmt(wound[1])}")
    return text


def _verdict(st: Result) -> list[str]:
    rows = [[LEVEL_TEXT.get(r["level"], r["level"]), r["family"], r["law"] or "none",
             _why(st, r)] for r in verdict(st)]
    return [
        "### Verdict: which law on which rig",
        "",
        "Rule (`rig_study.verdict`): among the laws that keep the arm (RMS e ≤ "
        f"{fmt(LOST)} rad on both profiles), the smallest Σ (RMS e / best RMS e + TV / best "
        "TV) over the two profiles, the bests taken among the laws that keep it: tracking "
        "and quiet valves weigh alike.",
        "",
        *table(["rig", "scenarios", "run", "why"], rows),
        "",
    ]


def markdown(st: Result, pictures: Sequence[str] = ()) -> list[str]:
    """The report's rig section, as lines of Markdown; ``pictures``: the figure files that
    :func:`~pam_arm_analysis.paper.studies.rig.figures.figures` wrote.
    """
    def sensing(name: str) -> dict:  # the limit the controller is told is the law's (below)
        return {k: v for k, v in RIG_CONTROLLER[name].items() if k != "delta_p_limit"}

    levels = [f"`{name}`: {LEVEL_TEXT.get(name, name)} (plant "
              + (", ".join(f"{k} = {v:.6g}" for k, v in RIG_LEVELS[name].items()) or "as printed")
              + (", controller " + ", ".join(f"{k} = {v}" for k, v in sensing(name).items())
                 if sensing(name) else "") + ")" for name in st.levels()]
    return [
        "## The rig beyond the paper: which law on which rig",
        "",
        f"Every law on {len(levels)} rig levels, scored on the truth (the plant's q, not the "
        "encoder's): " + "; ".join(levels) + ". Tracking: RMS and max e over t ≥ 10 s on the "
        "sines, over the last 10 s of each level on the steps (a law whose RMS e exceeds "
        f"{fmt(LOST)} rad has lost the arm). Chattering: total variation (TV) of the command "
        "ΔP and its power share above 10 Hz. Saturated: the share of the run with the "
        "command at the valves' limit. Windup: the largest |z|/b while saturated (z the "
        "law's integral term). Recovery: after each saturated stretch, the time until |e| ≤ "
        f"{fmt(E_TOLERANCE)} rad, the worst of them. The CSMC variant has a boundary layer "
        f"φ = {fmt(BOUNDARY_LAYER)} rad/s. The conditioned STA and ASTA are told the valves' "
        "limit (controller `delta_p_limit`): the command is clipped there, and the integral "
        "(Seeber & Reichhartinger's conditioning) and the ASTA's gain stop winding up.",
        "",
        *_workspace(st),
        "### Every law on every rig",
        "",
        *_tables(st),
        *_monte_carlo(st),
        *_windup(st),
        *_scan(st),
        *_verdict(st),
        f"Computed in {st.wall_time:.0f} s.",
        "",
        *[f"![{Path(name).stem}]({name})\n" for name in pictures],
    ]
