"""The paper's claims, each with our number and a verdict. No ROS here.

Every number comes from the :class:`~pam_arm_analysis.paper.study.Study`; every verdict is decided
from those numbers by a rule written beside it, so a change in the numerics changes the
verdicts with it. One function per claim, each returning its row (or None where the study
lacks the runs it needs); :data:`CLAIMS` lists them in the report's order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pam_arm_analysis.formatting import DEG, LABEL, fmt
from pam_arm_analysis.loop.metrics import P0
from pam_arm_analysis.paper.study import K2, NAMES, STA_BOUND, Study, eq30, parameter, segment
from pam_arm_common.names import CONTROLLER_NODE, run_name
from pam_arm_sim.model import preset

__all__ = ["claims", "Claim", "CLAIMS"]

#: The paper's model, for the constants its claims rest on (b, δ7).
PAPER = preset("paper")
#: mgl/(ml² + I): the gravity term δ7 of eq. 14 [rad/s²].
GRAVITY = -PAPER.positive[6]
#: Γm of eq. 30 as the paper takes it (the default of ``sta_conditions``).
GAMMA_M = 0.9


@dataclass(frozen=True)
class Claim:
    """One statement of the paper, our figure for it and the verdict."""

    where: str  #: figure, equation or section of the paper
    claim: str  #: what the paper says
    ours: str  #: what we measure
    verdict: str  #: "holds", "partly" or "does not hold"
    why: str  #: the reason, and the rule the verdict follows


def _verdict(ok: bool, partly: bool = False) -> str:
    return "holds" if ok else ("partly" if partly else "does not hold")


def _fig4_tracking(st: Study) -> Claim:
    cs = st.metrics["csmc_sines"]
    c0 = segment(cs, 0.0)
    return Claim(
        "Fig. 4", "CSMC: desired and actual angle match after a few seconds (sines, q0 = 1 rad)",
        f"|e| ≤ {fmt(cs.e_tolerance)} rad ({fmt(cs.e_tolerance * DEG)}°) for good from "
        f"t = {fmt(c0.settling_time)} s; RMS e over t ≥ {fmt(cs.settle)} s = "
        f"{fmt(cs.rms_error * 1e3)} mrad", _verdict(c0.settling_time <= 10.0),
        "rule: settled within 10 s. The reaching phase takes "
        f"{fmt(c0.reaching_time)} s (s0 = {fmt(c0.s0)} rad/s), then e decays as e^(−λt) on s = 0.")


def _figs5_7_chattering(st: Study) -> Claim:
    cs, ss = st.metrics["csmc_sines"], st.metrics["sta_sines"]
    relay = 2.0 * parameter(st.runs["csmc_sines"], CONTROLLER_NODE, "csmc.gain", 1.0) / PAPER.b
    ok = cs.total_variation > 50.0 * ss.total_variation and cs.high_frequency_rms > 10.0
    return Claim(
        "Figs. 5-7", "CSMC: the velocity oscillates, ΔP and torque chatter heavily; the "
        "command cannot be implemented",
        f"ΔP: total variation {fmt(cs.total_variation)} kPa/s, {fmt(cs.high_frequency_rms)} kPa "
        f"RMS above {fmt(cs.cutoff)} Hz (a relay flip is 2k/b = {fmt(relay)} kPa); torque "
        f"{fmt(cs.torque_total_variation)} N·m/s; q̇ {fmt(cs.velocity_high_frequency_rms * 1e3)} "
        f"mrad/s RMS above {fmt(cs.cutoff)} Hz", _verdict(ok),
        "rule: more than 50× the STA's total variation and > 10 kPa RMS above the cut-off. "
        f"The velocity ripple is real but small ({fmt(cs.velocity_high_frequency_rms * 1e3)} "
        "mrad/s): the arm's inertia integrates the relay; it shows in the zoom of "
        "fig05_10_velocity_sines.png, not at the paper's scale.")


def _fig9_faster(st: Study) -> Claim:
    ss = st.metrics["sta_sines"]
    c0, s0 = segment(st.metrics["csmc_sines"], 0.0), segment(ss, 0.0)
    return Claim(
        "Fig. 9", "STA: the angle response is faster than with CSMC",
        f"|e| ≤ {fmt(ss.e_tolerance)} rad from t = {fmt(s0.settling_time)} s (CSMC "
        f"{fmt(c0.settling_time)} s); s first reaches |s| ≤ {fmt(ss.s_threshold)} at "
        f"{fmt(s0.reaching_time)} s (CSMC {fmt(c0.reaching_time)} s)",
        _verdict(s0.settling_time < c0.settling_time),
        f"rule: the error settles earlier. At the start |s0| = {fmt(abs(s0.s0))} rad/s, so the "
        f"STA's proportional term λ√|s0| = {fmt(2.0 * math.sqrt(abs(s0.s0)))} rad/s² beats the "
        "relay's k = 1.")


def _figs10_12_smooth(st: Study) -> Claim:
    cs, ss = st.metrics["csmc_sines"], st.metrics["sta_sines"]
    ratio = cs.total_variation / ss.total_variation
    return Claim(
        "Figs. 10-12", "STA: no chattering in velocity, ΔP or torque",
        f"ΔP total variation {fmt(ss.total_variation)} kPa/s (1/{fmt(ratio)} of CSMC's), "
        f"{fmt(ss.high_frequency_rms)} kPa RMS above {fmt(ss.cutoff)} Hz (CSMC "
        f"{fmt(cs.high_frequency_rms)}); torque {fmt(ss.torque_total_variation)} N·m/s",
        _verdict(ratio > 50.0), "rule: total variation below 1/50 of the CSMC's. The sign "
        "function sits under the integral (eq. 29), so ΔP is continuous.")


def _abstract_lower_error(st: Study) -> Claim:
    cs, ss = st.metrics["csmc_sines"], st.metrics["sta_sines"]
    return Claim(
        "Abstract, §5", "STA: lower tracking error than CSMC",
        f"RMS e over t ≥ {fmt(ss.settle)} s: STA {fmt(ss.rms_error * 1e3)} mrad, CSMC "
        f"{fmt(cs.rms_error * 1e3)} mrad; max |e|: {fmt(ss.max_error * 1e3)} vs "
        f"{fmt(cs.max_error * 1e3)} mrad", _verdict(ss.rms_error < cs.rms_error),
        "rule: smaller RMS. The relay leaves s in a band of ≈ k·dt around 0, the STA drives "
        "s to ≈ 0 (second-order sliding, |s| ~ dt²).")


def _high_overshoot(st: Study, fig: str, law: str) -> Claim:
    """Figs. 13 and 19: the steps followed with high overshoot."""
    m = st.metrics[run_name(law, "steps")]
    step, first = segment(m, 20.0), segment(m, 0.0)
    return Claim(
        fig, f"{LABEL[law]}: follows the steps with high overshoot",
        f"overshoot {fmt(step.overshoot_percent)} % of the 100° step "
        f"({fmt(step.overshoot * DEG)}°), {fmt(first.overshoot_percent)} % after the start "
        f"({fmt(first.overshoot * DEG)}°)", _verdict(step.overshoot_percent >= 10.0),
        "rule: ≥ 10 % is 'high'. On s = 0 the error obeys ė = −λe and decays without "
        "overshoot; only the reaching phase (CSMC) or the twisting around s = 0 (STA) can "
        "overshoot. The paper gives no surface slope λ (docs/paper.md: λ = 1 assumed), "
        "which the overshoot depends on.")


def _fig13_overshoot(st: Study) -> Claim:
    return _high_overshoot(st, "Fig. 13", "csmc")


def _fig19_overshoot(st: Study) -> Claim:
    return _high_overshoot(st, "Fig. 19", "sta")


def _fig17_start(st: Study) -> Claim:
    run = st.runs["csmc_steps"]
    e0 = float(run.e[0])
    return Claim(
        "Fig. 17", "the phase plane starts at e = 1, ė = 0",
        f"e(0) = {fmt(e0)} rad, ė(0) = {fmt(float(run.e_dot[0]))} rad/s",
        _verdict(abs(e0 - 1.0) < 0.05),
        "q0 = 1 rad (57.2958°) and a first level of 50° give e(0) = 1 − 0.8727 = 0.127 rad: "
        "the text and the settings cannot both hold; we follow the settings (docs/paper.md).")


def _fig17_sliding(st: Study) -> Claim:
    cst = st.metrics["csmc_steps"]
    c1 = segment(cst, 20.0)
    ok = (c1.surface_overshoot <= 2.0 * cst.s_threshold
          and st.metrics["csmc_sines"].high_frequency_rms > 10.0)
    return Claim(
        "Fig. 17", "CSMC: a reaching phase, then the state slides along s = 0 to the origin, "
        "chattering",
        f"after the 100° step s crosses 0 at {fmt(c1.reaching_time)} s and then stays within "
        f"±{fmt(c1.surface_overshoot)} rad/s of it (the relay's band)", _verdict(ok),
        "rule: once reached, s stays within 2× the reaching threshold.")


def _fig18_reaching(st: Study) -> Claim:
    cst = st.metrics["csmc_steps"]
    c1, c_first = segment(cst, 20.0), segment(cst, 0.0)
    # Mean of ṡ over the reaching phase is −s0/T; eq. 26 then gives the mean Δf.
    mean_df = -c1.s0 / c1.reaching_time + math.copysign(1.0, c1.s0)
    return Claim(
        "Fig. 18", "CSMC: s jumps at each step and reaches zero after about three seconds",
        f"after the 100° step (s0 = {fmt(c1.s0)} rad/s): {fmt(c1.reaching_time)} s; after the "
        f"start (s0 = {fmt(c_first.s0)} rad/s): {fmt(c_first.reaching_time)} s",
        _verdict(2.0 <= c1.reaching_time <= 4.0),
        "rule: 2-4 s after the 100° step. In the reaching phase ṡ = Δf − k sign(s) (eq. 26), "
        f"so T = |s0|/(k − sign(s0)·mean Δf), mean Δf = {fmt(mean_df)} rad/s² here; the first "
        "segment "
        "starts from e = 0.127 rad (not 1), hence its short reaching.")


def _fig24_sta_later(st: Study) -> Claim:
    sst = st.metrics["sta_steps"]
    c1, s1 = segment(st.metrics["csmc_steps"], 20.0), segment(sst, 20.0)
    later = s1.surface_settling_time - c1.reaching_time
    first_faster = s1.reaching_time < c1.reaching_time
    ok = (not first_faster) and 0.5 <= later <= 1.5
    partly = s1.surface_settling_time > c1.reaching_time
    return Claim(
        "Fig. 24", "STA: s needs about four seconds to reach zero after the jump, one second "
        "more than CSMC",
        f"first |s| ≤ {fmt(sst.s_threshold)} at {fmt(s1.reaching_time)} s (CSMC "
        f"{fmt(c1.reaching_time)} s); s overshoots to {fmt(s1.surface_overshoot)} rad/s, twists "
        f"back and stays within ±{fmt(sst.s_threshold)} from {fmt(s1.surface_settling_time)} s, "
        f"{fmt(later)} s after the CSMC", _verdict(ok, partly),
        "rule: holds if the STA is the slower to reach and 0.5-1.5 s slower; partly if only "
        "its settling on s = 0 is later. At the jump λ√|s0| = "
        f"{fmt(2.0 * math.sqrt(abs(s1.s0)))} rad/s² exceeds k = 1, so the STA is the faster to "
        "reach s = 0; it then overshoots (the twisting of Fig. 2), and counting until |s| "
        "stays at zero it is later than the CSMC, by less than the paper's second.")


def _eq28_gain(st: Study) -> Claim:
    worst = max(d["max_abs"] for d in st.disturbance.values())
    where = max(st.disturbance, key=lambda n: st.disturbance[n]["max_abs"])
    return Claim(
        "eq. 28, §3", "k = 1 is enough to cancel the uncertainties (k > |Δf|)",
        f"max |Δf| along the four runs = {fmt(worst)} rad/s² ({where}); per run: "
        + ", ".join(f"{n} {fmt(d['max_abs'])}" for n, d in st.disturbance.items()),
        _verdict(worst < 1.0),
        "rule: max |Δf| < k. Δf = 0.05·f0 here (all δ +5 %), dominated by 0.05·δ7 cos q "
        f"(≤ {fmt(0.05 * GRAVITY)} rad/s² at |cos q| = 1); the margin is small: an arm working "
        f"near q = 0 or π with {fmt(100 / GRAVITY)} % error in δ7 would break eq. 28.")


def _k2_chatters_more(st: Study) -> Claim | None:
    if K2 not in st.metrics:
        return None
    cs, k2 = st.metrics["csmc_sines"], st.metrics[K2]
    return Claim(
        "§3", "choosing k > 1 causes more chattering in the control action",
        f"k = 2: ΔP total variation {fmt(k2.total_variation)} kPa/s "
        f"({fmt(k2.total_variation / cs.total_variation)}× k = 1), "
        f"{fmt(k2.high_frequency_rms)} kPa RMS above {fmt(k2.cutoff)} Hz (k = 1: "
        f"{fmt(cs.high_frequency_rms)}); RMS e {fmt(k2.rms_error * 1e3)} mrad (k = 1: "
        f"{fmt(cs.rms_error * 1e3)})", _verdict(k2.total_variation > cs.total_variation),
        "rule: larger total variation. Each flip is 2k/b, twice as large, and the tracking "
        "does not improve.")


def _measured_phi(st: Study) -> tuple[float, float]:
    """Φ as measured: max |dΔf/dt| along the STA's sines, and along both STA runs [rad/s³]."""
    sta = [st.disturbance[n]["phi"] for n in ("sta_sines", "sta_steps")]
    return sta[0], max(sta)


def _eq30_as_printed(st: Study) -> Claim:
    cond = eq30()
    return Claim(
        "eq. 30, §3", "λ² ≥ 4ΦΓM(W+Φ)/(Γm²Γm(W−Φ)) = 3.6885 ⇒ λ ≥ 1.9205, so λ = 2",
        f"the printed formula gives {fmt(cond.lambda_squared_min, 5)} ⇒ λ ≥ "
        f"{fmt(cond.lambda_min, 4)}; λ = 2 gives λ² = 4",
        _verdict(cond.lambda_ok),
        "3.6885 = 4ΦΓM²/Γm⁴, an arithmetic slip (docs/paper.md): λ = 2 breaks the paper's own "
        "sufficient condition. Sufficient, not necessary: see the next row and the eq. 30 "
        "section.")


def _eq30_converges_anyway(st: Study) -> Claim:
    m = st.metrics
    ss, s1 = m["sta_sines"], segment(m["sta_steps"], 20.0)
    phi_sines, phi = _measured_phi(st)
    extra = ""
    if STA_BOUND[1] in m:
        b1 = segment(m[STA_BOUND[1]], 20.0)
        extra = (f"; with λ = {fmt(st.eq30_gain)} (meets the bound): first reach "
                 f"{fmt(b1.reaching_time)} s, settled {fmt(b1.surface_settling_time)} s, RMS e "
                 f"(sines) {fmt(m[STA_BOUND[0]].rms_error * 1e3)} mrad")
    converged = (not math.isnan(s1.surface_settling_time)) and ss.rms_error < 1e-3
    return Claim(
        "eq. 30, §3", "(what the loop does anyway with λ = 2)",
        f"STA converges: RMS e (sines) {fmt(ss.rms_error * 1e3)} mrad; after the 100° step s "
        f"is at zero for good from {fmt(s1.surface_settling_time)} s" + extra,
        _verdict(converged),
        "rule: s settles and RMS e < 1 mrad. The true bound on φ = dΔf/dt is not Φ = 0.5: "
        f"along the STA runs max |dΔf/dt| = {fmt(phi_sines)} (sines) and "
        f"{fmt(st.disturbance['sta_steps']['phi'])} rad/s³ (steps), so with γ = 1 exactly even "
        f"W > Φ fails on the steps (W = 1 < {fmt(phi)}); the bounds are conservative enough "
        "that the loop converges anyway.")


def _eq30_w(st: Study) -> Claim:
    cond = eq30()
    phi_sines, phi = _measured_phi(st)
    return Claim(
        "eq. 30, §3", "W > Φ/Γm = 0.5556, so W = 1",
        f"Φ/Γm = {fmt(cond.W_min, 4)} with the paper's Φ = 0.5; with the measured Φ: "
        f"{fmt(phi_sines / GAMMA_M)} (sines), {fmt(phi / GAMMA_M)} (steps)",
        _verdict(cond.W_ok and phi / GAMMA_M < 1.0, partly=cond.W_ok),
        "rule: holds for the assumed and the measured Φ; partly if only for the assumed one.")


def _pressure_beyond_p0(st: Study) -> Claim:
    m = st.metrics
    peak = max(m[n].peak_delta_p for n in NAMES)
    over = {n: m[n].over_p0 for n in NAMES}
    return Claim(
        "Figs. 6, 11, 15, 21; docs/paper.md", "ΔP is a pressure difference the muscles can make "
        "(each muscle at P0 ∓ ΔP ≥ 0; the paper sets no limit)",
        f"peak |ΔP| {fmt(peak)} kPa; time with |ΔP| > P0 = {fmt(P0)} kPa: "
        + ", ".join(f"{n} {fmt(v)} s of {fmt(m[n].duration)} s" for n, v in over.items()),
        _verdict(peak <= P0),
        "rule: |ΔP| ≤ P0. Holding the arm against gravity alone takes |ΔP| = "
        f"{fmt(GRAVITY / PAPER.b)}·|cos q| kPa (δ7/b), more than P0 whenever |cos q| > "
        f"{fmt(P0 * PAPER.b / GRAVITY)}: one muscle would need a negative absolute pressure for "
        "most of each run. Physically impossible; a faithful reproduction keeps the limit off "
        "(plant parameter delta_p_limit) and reports it.")


def _monte_carlo_robust(st: Study) -> Claim | None:
    if not st.monte_carlo:
        return None
    c, s = st.monte_carlo["csmc"], st.monte_carlo["sta"]
    ok = (s["summary"]["total_variation"]["max"] * 50.0 < c["min_total_variation"]
          and s["summary"]["rms_error"]["max"] < c["summary"]["rms_error"]["median"])
    return Claim(
        "Abstract", "the comparison holds under parameter uncertainty",
        f"{c['runs']} runs per law, each δ_i drawn within ±{100 * c['uncertainty']:g} %: "
        f"worst STA total variation {fmt(s['summary']['total_variation']['max'])} kPa/s vs "
        f"best CSMC {fmt(c['min_total_variation'])}; worst STA RMS e "
        f"{fmt(s['summary']['rms_error']['max'] * 1e3)} mrad vs median CSMC "
        f"{fmt(c['summary']['rms_error']['median'] * 1e3)}", _verdict(ok),
        "rule: in every draw the STA chatters < 1/50 as much, and its worst RMS error is "
        "below the CSMC's median.")


#: The claims in the report's order: each takes the Study and returns its row, or None.
CLAIMS: tuple[Callable[[Study], Claim | None], ...] = (
    _fig4_tracking, _figs5_7_chattering, _fig9_faster, _figs10_12_smooth,
    _abstract_lower_error, _fig13_overshoot, _fig19_overshoot, _fig17_start, _fig17_sliding,
    _fig18_reaching, _fig24_sta_later, _eq28_gain, _k2_chatters_more, _eq30_as_printed,
    _eq30_converges_anyway, _eq30_w, _pressure_beyond_p0, _monte_carlo_robust,
)


def claims(st: Study) -> list[Claim]:
    """Every claim of the paper that a run can check, with our number and a verdict."""
    return [row for row in (claim(st) for claim in CLAIMS) if row is not None]
