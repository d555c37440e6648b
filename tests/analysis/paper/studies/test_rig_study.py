"""The rig study (pam_arm_analysis.paper.studies.rig): the feasible workspace, the scores on
the truth, the verdict, the section."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, replace

import numpy as np
import pytest

from pam_arm_analysis.formatting import fmt
from pam_arm_analysis.loop.simulate import Run, draw_factors, simulate
from pam_arm_analysis.paper import report, sections
from pam_arm_analysis.paper.studies.rig import figures as rig_figures
from pam_arm_analysis.paper.studies.rig import study as rig_study
from pam_arm_analysis.paper.studies.rig import text as rig_text
from pam_arm_analysis.paper.studies.rig.study import Case, Result, Score
from pam_arm_analysis.paper.studies.rig.workspace import (
    LIMITS,
    feasible_band,
    feasible_scenario,
    holding_pressure,
)
from pam_arm_reference.trajectories import make_reference
from pam_arm_sim.model import preset

DURATION = 40.0  # long enough for both levels of the steps to be held for 10 s


@pytest.fixture(scope="module")
def small():
    """The study on the 400 kPa level only, three laws, 40 s runs, two Monte Carlo draws."""
    return rig_study.run(levels=("limit",), draws=2, monte_carlo_level="limit",
                         duration=DURATION, workers=2, laws=("CSMC", "STA", "STA, conditioned"))


# -- the feasible workspace -------------------------------------------------------------------


def test_the_holding_pressure_holds_the_arm_still():
    model = preset("paper")
    for q in (0.3, 1.0, math.pi / 2, 2.5):
        dp = holding_pressure(q, model)
        assert model.acceleration(q, 0.0, dp) == pytest.approx(0.0, abs=1e-9)
    # About 981·cos q kPa: gravity dominates (Table 3).
    assert holding_pressure(1.0, model) == pytest.approx(981.0 * math.cos(1.0), rel=0.02)


@pytest.mark.parametrize("limit", LIMITS)
def test_the_band_is_where_every_plant_within_5_percent_is_held_within_the_limit(limit):
    low, high = feasible_band(limit)
    nominal = preset("paper")
    plants = [nominal.perturbed(u) for u in (-0.05, 0.0, 0.05)]

    def needed(q):
        return max(abs(holding_pressure(q, m)) for m in plants)

    assert needed(low) == pytest.approx(limit, abs=1e-6)
    assert needed(high) == pytest.approx(limit, abs=1e-6)
    inside = np.linspace(low + 1e-6, high - 1e-6, 200)
    assert all(needed(q) < limit for q in inside)
    assert needed(low - 1e-3) > limit and needed(high + 1e-3) > limit


def test_a_wider_limit_gives_a_wider_band_and_no_limit_is_refused():
    (lo4, hi4), (lo6, hi6) = feasible_band(400.0), feasible_band(600.0)
    assert lo6 < lo4 < hi4 < hi6
    lo1, hi1 = feasible_band(1.0)  # 1 kPa: a sliver about the pose that needs nothing
    assert lo4 < lo1 < hi1 < hi4 and hi1 - lo1 < 0.01
    with pytest.raises(ValueError, match="must be > 0 kPa"):
        feasible_band(0.0)


@pytest.mark.parametrize("profile", ["sines", "steps"])
def test_the_feasible_scenarios_stay_inside_the_400_kpa_band_and_the_paper_ones_do_not(profile):
    low, high = feasible_band(400.0)
    for scenario, inside in ((feasible_scenario(profile), True),
                             (rig_study.Case("ideal", "paper", profile, "CSMC").scenario(), False)):
        reference = make_reference(scenario.reference)
        q = [reference(t)[0] for t in np.linspace(0, scenario.plant.duration, 5001)]
        q.append(scenario.plant.initial_position)
        assert (low <= min(q) and max(q) <= high) is inside


# -- scores on the truth ----------------------------------------------------------------------


def _run(t, q, q_d, delta_p, integral=None) -> Run:
    zeros = np.zeros(len(t))
    return Run(t=t, q=q, qdot=zeros, tau=zeros, q_d=q_d, qdot_d=zeros, qddot_d=zeros,
               e=zeros, e_dot=zeros, s=zeros, u_eq=zeros, u_sw=zeros, delta_p=delta_p,
               applied=delta_p, integral=zeros if integral is None else integral)


def test_the_score_of_hand_made_sines():
    dt = 0.001
    t = np.arange(20000) * dt  # 20 s
    q_d = np.full(len(t), 1.5)
    e = np.where(t < 10.0, 0.2, 0.02 * np.sin(2 * np.pi * t))  # tracked from 10 s: RMS 0.02/√2
    dp = np.zeros(len(t))
    dp[(t >= 1.0) & (t < 2.0)] = 400.0   # saturated 1-2 s
    dp[(t >= 2.0) & (t < 2.02)] = 399.0  # a 20 ms gap: the same stretch
    dp[(t >= 2.02) & (t < 3.0)] = -400.0
    integral = np.where(dp == -400.0, -0.5, 0.1)  # z [rad/s²]
    b = 0.02
    # The controller's e is zeros: the score must use q − q_d, the truth.
    s = rig_study.score(_run(t, q_d + e, q_d, dp, integral), "sines", 400.0, b)
    assert s.rms_error == pytest.approx(0.02 / math.sqrt(2), rel=1e-3)
    assert s.max_error == pytest.approx(0.02, rel=1e-6)
    assert s.saturated == pytest.approx(1.98 / 20.0)
    assert s.windup == pytest.approx(0.5 / b)
    # One stretch ending at 2.999 s; |e| ≤ 0.01 rad first at t = 10 s.
    assert s.recovery == pytest.approx(10.0 - 2.999)
    assert s.total_variation == pytest.approx((400 + 1 + 799 + 400) / 20.0)
    assert not s.lost


def test_recovery_is_never_when_the_error_stays_large_and_undefined_without_an_exit():
    t = np.arange(15000) * 0.001  # 15 s: tracking is scored from 10 s
    q_d = np.zeros(len(t))
    dp = np.where(t < 1.0, 500.0, 0.0)
    never = rig_study.score(_run(t, q_d + 0.1, q_d, dp), "sines", 400.0, 1.0)
    assert math.isinf(never.recovery)
    to_the_end = rig_study.score(_run(t, q_d, q_d, np.full(len(t), 500.0)), "sines", 400.0,
                                 1.0)
    assert math.isnan(to_the_end.recovery)
    unlimited = rig_study.score(_run(t, q_d, q_d, dp), "sines", 0.0, 1.0)
    assert unlimited.saturated == 0.0 and unlimited.windup == 0.0


def test_a_run_that_diverges_is_not_finite_and_lost():
    t = np.arange(100) * 0.001
    q = np.full(100, np.nan)
    s = rig_study.score(_run(t, q, np.zeros(100), np.zeros(100)), "sines", 400.0, 1.0)
    assert not s.finite and s.lost


def test_a_case_scores_what_simulate_gives_on_the_truth():
    case = Case("limit", "feasible", "steps", "STA", duration=DURATION)
    _, found, run = rig_study.run_case(case, keep=True)
    direct = simulate(case.scenario())
    np.testing.assert_array_equal(run.q, direct.q)
    t = np.asarray(direct.t)
    held = ((t >= 10) & (t < 20)) | ((t >= 30) & (t < 40))
    e = (direct.q - direct.q_d)[held]
    assert found.rms_error == pytest.approx(float(np.sqrt(np.mean(e * e))), rel=1e-12)
    sat = np.abs(direct.delta_p) >= 400.0 * (1 - 1e-12)
    assert found.saturated == pytest.approx(float(np.mean(sat)))
    assert sat.any()  # the steps near the band's edges do saturate
    assert found.windup == pytest.approx(np.max(np.abs(direct.integral[sat])) / preset("paper").b)


def test_a_monte_carlo_draw_is_its_own_plant_and_noise(small):
    factors = draw_factors(2, 0.05, 0)
    for law in ("CSMC", "STA"):
        scores = small.monte_carlo[("sines", law)]
        assert len(scores) == 2 and scores[0].rms_error != scores[1].rms_error
        case = Case("limit", "feasible", "sines", law, 1, DURATION)
        np.testing.assert_equal(asdict(rig_study.run_case(case, factors[:, 1])[1]),
                                asdict(scores[1]))  # NaN (no recovery) equal to NaN


# -- the verdict ------------------------------------------------------------------------------


def _score(rms, tv):
    return Score(rms, rms, tv, 0.0, 0.0, 0.0, math.nan, True)


def _hand_study(table: dict) -> Result:
    scores = {}
    for (level, family, law), (sines, steps) in table.items():
        scores[(level, family, "sines", law)] = _score(*sines)
        scores[(level, family, "steps", law)] = _score(*steps)
    return Result({}, scores, {})


def test_the_verdict_weighs_tracking_and_quiet_valves_alike():
    st = _hand_study({
        ("x", "paper", "A"): ((1e-3, 100.0), (1e-3, 100.0)),
        ("x", "paper", "B"): ((2e-3, 10.0), (2e-3, 10.0)),
        ("x", "paper", "C"): ((1.0, 1.0), (1e-3, 1.0)),        # lost on the sines
        ("x", "feasible", "A"): ((1.0, 1.0), (1.0, 1.0)),
        ("x", "feasible", "B"): ((0.5, 1.0), (0.5, 1.0)),
    })
    paper, feasible = rig_study.verdict(st)
    # Among A and B (C lost): A costs (1 + 10)·2 = 22, B (2 + 1)·2 = 6.
    assert paper["law"] == "B" and paper["runner_up"] == "A"
    assert paper["cost"] == {"A": pytest.approx(22.0), "B": pytest.approx(6.0)}
    assert feasible["law"] is None and feasible["least_bad"] == "B"


# -- the report's section ---------------------------------------------------------------------


def test_the_section_states_the_scores_and_the_verdict(small):
    text = "\n".join(rig_text.markdown(small))
    s = small.get("limit", "feasible", "steps", "STA")
    assert (f"| limit | STA | {fmt(s.rms_error)} | {fmt(s.max_error)} | "
            f"{fmt(s.total_variation)} |") in text
    for row in rig_study.verdict(small):
        assert (row["law"] or "none") in text
    low, high = small.bands[400.0]
    assert f"±400 kPa for q in {fmt(low)}–{fmt(high)} rad" in text
    # Change one number: the text follows.
    worse = replace(s, rms_error=0.5)
    changed = Result(small.bands, {**small.scores, ("limit", "feasible", "steps", "STA"): worse},
                       small.monte_carlo)
    assert "| limit | STA | 0.500 (lost) |" in "\n".join(rig_text.markdown(changed))


def test_the_figures_draw_the_band_and_the_scores(small, tmp_path):
    drawn = rig_figures.draw(small)
    assert set(drawn) == {"rig_workspace", "rig_laws"}  # no traces kept at level `limit`
    spans = [p for p in drawn["rig_workspace"].axes[0].patches]
    widths = sorted(round(p.get_width(), 6) for p in spans)
    expected = sorted(round((hi - lo) * 180 / math.pi, 6) for lo, hi in small.bands.values())
    assert widths == expected
    bars = drawn["rig_laws"].axes[0].patches  # RMS e on the feasible sines, law by law
    heights = [b.get_height() for b in bars]
    want = [max(small.get("limit", "feasible", "sines", law).rms_error, 1e-9)
            for law in small.laws("limit")]
    assert heights == pytest.approx(want)


def test_the_report_takes_the_section_made(small, tmp_path, paper_runs):
    path = report.reproduce(tmp_path, runs=paper_runs, monte_carlo_runs=0, extras=False,
                            draw=False, sections=[sections.RIG.made(small)])
    text = path.read_text()
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings[-1] == "## The rig beyond the paper: which law on which rig"
    document = json.loads((tmp_path / "metrics.json").read_text())
    runs = document["rig_study"]["runs"]
    assert len(runs) == len(small.scores)
    first = runs[0]
    key = (first["level"], first["family"], first["profile"], first["law"])
    assert first["rms_error"] == small.scores[key].rms_error
    assert document["rig_study"]["verdict"][0]["law"] == rig_study.verdict(small)[0]["law"]


def test_the_scan_names_the_smallest_lipschitz_constant_that_keeps_the_arm():
    scan = {("STA", 0.5, "sines"): _score(1.0, 1.0), ("STA", 0.5, "steps"): _score(1e-3, 1.0),
            ("STA", 1.0, "sines"): _score(2e-3, 5.0), ("STA", 1.0, "steps"): _score(1e-3, 5.0),
            ("STA", 2.0, "sines"): _score(3e-3, 9.0), ("STA", 2.0, "steps"): _score(2e-3, 9.0),
            ("ASTA", 0.5, "sines"): _score(1e-3, 1.0), ("ASTA", 0.5, "steps"): _score(1e-3, 1.0),
            ("ASTA", 1.0, "sines"): _score(1e-3, 1.0), ("ASTA", 1.0, "steps"): _score(1.0, 1.0),
            ("ASTA", 2.0, "sines"): _score(1e-3, 1.0), ("ASTA", 2.0, "steps"): _score(1e-3, 1.0)}
    text = "\n".join(rig_text._scan(Result({}, {}, {}, scan)))
    # STA needs 1, the ASTA loses the steps at 1: 2 is the smallest for both.
    assert "the smallest L that keeps the arm on both with every one of them is 2.00 rad/s²" in text
    assert "| STA | 0.500 | 1.00 (lost) | 1.00 | 0.00100 | 1.00 |" in text
    lost = {k: _score(1.0, 1.0) for k in scan}
    assert "no L of the scan keeps the arm" in "\n".join(rig_text._scan(Result({}, {}, {}, lost)))


def test_the_windup_sentence_compares_each_law_with_the_valves_limit():
    def wound(w):
        return Score(3.0, 3.0, 1.0, 0.0, 0.9, w, math.inf, True)

    scores = {("limit", "paper", p, law): wound(w) for p in ("sines", "steps")
              for law, w in (("STA", 4000.0), ("STA, conditioned", 60.0))}
    text = "\n".join(rig_text._windup(Result({}, scores, {})))
    assert "every law loses the arm" in text
    assert "at `limit`: STA = 4000; STA, conditioned = 60.0 (the valves stop at 400 kPa)" in text
    assert "Past what the valves can give: STA." in text
