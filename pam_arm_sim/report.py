"""The paper reproduced: its four scenarios, every claim checked, figures like its Figs. 4-24.
No ROS here.

:func:`reproduce` runs CSMC and STA on the sines (eq. 32, 100 s) and the steps (60 s) of
section 4 — or takes runs already made (e.g. read back from bags) — plus a few runs that test
the paper's side remarks (k = 2, the λ that eq. 30 really asks for) and a Monte Carlo study,
and writes a folder with ``report.md``, ``metrics.json`` and PNG figures. Every number in
the report comes from :mod:`pam_arm_sim.metrics`; every verdict is decided from those numbers
by a rule written beside it, so a change in the numerics changes the verdicts with it.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from matplotlib.figure import Figure

from pam_arm_control.law import SuperTwisting, sta_conditions
from pam_arm_sim import metrics
from pam_arm_sim.metrics import P0, Metrics
from pam_arm_sim.model import BatchModel, preset
from pam_arm_sim.simulate import PAPER_SCENARIOS, Run, Scenario, simulate, simulate_batch

__all__ = ["reproduce", "paper_runs", "study", "claims", "Claim", "Study", "NAMES",
           "MONTE_CARLO_RUNS"]

#: Names of the paper's four runs, as :attr:`Scenario.name`.
NAMES = tuple(s.name for s in PAPER_SCENARIOS)
#: Monte Carlo runs per law in :func:`reproduce` (about 10 s per law on two cores).
MONTE_CARLO_RUNS = 200
#: Extra runs: the paper's side remarks (section 3) put to the test.
K2 = "csmc_sines_k2"
STA_BOUND = ("sta_sines_eq30", "sta_steps_eq30")

_LABEL = {"csmc": "CSMC", "sta": "STA"}
_DEG = 180.0 / math.pi

Progress = Callable[[str], None]


def _quiet(message: str) -> None:
    del message


def _scenarios() -> dict[str, Scenario]:
    return {s.name: s for s in PAPER_SCENARIOS}


def _eq30_gain() -> float:
    """The smallest λ (to 0.01) that eq. 30, as printed, accepts with the paper's Φ, Γm, ΓM
    and W = 1."""
    bound = sta_conditions(SuperTwisting(3.0, 1.0, 0.5), warn=False).lambda_min
    return math.ceil(bound * 100.0) / 100.0


def _extra_scenarios() -> dict[str, Scenario]:
    lam = _eq30_gain()
    by_name = _scenarios()
    return {
        K2: by_name["csmc_sines"].with_parameters(controller={"csmc.gain": 2.0}),
        STA_BOUND[0]: by_name["sta_sines"].with_parameters(controller={"sta.gain": lam}),
        STA_BOUND[1]: by_name["sta_steps"].with_parameters(controller={"sta.gain": lam}),
    }


def _ticker(progress: Progress, what: str, every: float = 1.0) -> Callable[[int, int], None]:
    """A ``progress(k, n)`` for the simulators that tells ``progress`` how far ``what`` is,
    at most once per ``every`` seconds of wall time, so that short runs stay quiet."""
    last = [time.perf_counter()]

    def tick(k: int, n: int) -> None:
        now = time.perf_counter()
        if now - last[0] >= every:
            last[0] = now
            progress(f"{what}: {100 * k // n:3d} %")

    return tick


def _run(name: str, scenario: Scenario, progress: Progress) -> Run:
    """One simulated run, telling ``progress`` how far it is and when it is done."""
    start = time.perf_counter()
    run = simulate(scenario, progress=_ticker(progress, name))
    progress(f"{name}: {len(run.t) * scenario.plant.dt:g} s simulated in "
             f"{time.perf_counter() - start:.1f} s")
    return run


def paper_runs(progress: Progress | None = None) -> dict[str, Run]:
    """The paper's four runs (``simulate.PAPER_SCENARIOS``), by name."""
    progress = progress or _quiet
    return {name: _run(name, scenario, progress) for name, scenario in _scenarios().items()}


@dataclass(frozen=True)
class Claim:
    """One statement of the paper, our figure for it and the verdict."""

    where: str  #: figure, equation or section of the paper
    claim: str  #: what the paper says
    ours: str  #: what we measure
    verdict: str  #: "holds", "partly" or "does not hold"
    why: str  #: the reason, and the rule the verdict follows


@dataclass
class Study:
    """Everything the report states, computed once: runs, metrics, the side studies."""

    runs: dict  #: name → Run: the four paper runs, then the extra ones
    sources: dict  #: name → "simulated" or "given"
    metrics: dict  #: name → Metrics
    #: name → {"max_abs": max |Δf| [rad/s²], "phi": max |dΔf/dt| [rad/s³], "jump": the
    #: largest jump of Δf where q̇ changes sign [rad/s²]}, for the paper's four runs
    disturbance: dict
    monte_carlo: dict  #: law → {"runs": R, "summary": BatchResult.summary(), ...}; empty if skipped
    eq30_gain: float  #: the λ of the extra STA runs


def _parameters(run: Run, node: str, name: str, default):
    return (run.parameters or {}).get(node, {}).get(name, default)


def _disturbance(run: Run) -> dict:
    """max |Δf|, max |dΔf/dt| (Φ of eq. 30) and the largest jump of Δf where q̇ changes sign,
    along a run, for the plant and controller models the run was made with."""
    nominal = preset(_parameters(run, "pam_arm_controller", "model", "paper"))
    true = preset(_parameters(run, "pam_arm_sim", "model", "paper")).perturbed(
        _parameters(run, "pam_arm_sim", "uncertainty", 0.05))
    q, qdot, dp = (np.asarray(x, float) for x in (run.q, run.qdot, run.delta_p))
    # q̈ of the true plant at t_k, with the ΔP that acts from t_k on.
    qddot = BatchModel(true, np.ones((8, 1))).acceleration(q, qdot, dp)
    df, df_dot = metrics.disturbance(q, qdot, qddot, nominal, true)
    flips = np.nonzero(np.diff(qdot > 0.0))[0]
    jump = float(np.max(np.abs(df[flips + 1] - df[flips]))) if len(flips) else 0.0
    return {"max_abs": float(np.max(np.abs(df))), "phi": float(np.max(np.abs(df_dot))),
            "jump": jump}


def study(runs: dict | None = None, progress: Progress | None = None,
          monte_carlo_runs: int = MONTE_CARLO_RUNS, seed: int = 0,
          extras: bool = True, monte_carlo_duration: float | None = None) -> Study:
    """Run (or take) the paper's four runs, the extra runs and the Monte Carlo batches, and
    measure them all.

    Parameters
    ----------
    runs : dict of str to Run, optional
        Runs already made, by name (see :data:`NAMES`); the missing ones are simulated.
    progress : callable taking a str, optional
        Told what is being done, every 10 % of each long run.
    monte_carlo_runs : int
        Runs per law of the Monte Carlo study on the sines; 0 skips it.
    seed : int
        Seed of the Monte Carlo draws.
    extras : bool
        Whether to simulate the extra runs (k = 2, λ of eq. 30).
    monte_carlo_duration : float, optional
        Length of each Monte Carlo run [s]; by default the sines' 100 s.
    """
    progress = progress or _quiet
    given = dict(runs or {})
    unknown = sorted(set(given) - set(NAMES))
    if unknown:
        raise ValueError(f"runs: unknown name(s) {', '.join(unknown)}: must be among "
                         f"{', '.join(NAMES)}")
    if not (isinstance(monte_carlo_runs, int) and monte_carlo_runs >= 0):
        raise ValueError(f"monte_carlo_runs = {monte_carlo_runs!r}: must be an integer >= 0")
    scenarios = _scenarios()
    all_runs, sources = {}, {}
    for name in NAMES:
        if name in given:
            all_runs[name], sources[name] = given[name], "given"
        else:
            all_runs[name], sources[name] = _run(name, scenarios[name], progress), "simulated"
    if extras:
        for name, scenario in _extra_scenarios().items():
            all_runs[name], sources[name] = _run(name, scenario, progress), "simulated"
    measured = {name: metrics.compute(run) for name, run in all_runs.items()}
    disturbance = {name: _disturbance(all_runs[name]) for name in NAMES}
    mc = {}
    for law in ("csmc", "sta") if monte_carlo_runs else ():
        scenario = scenarios[f"{law}_sines"]
        if monte_carlo_duration is not None:
            scenario = scenario.with_parameters(plant={"duration": monte_carlo_duration})
        n = scenario.plant.steps
        settle = min(10.0, scenario.plant.duration / 2)
        what = f"Monte Carlo {law}, {monte_carlo_runs} runs × {n * scenario.plant.dt:g} s"
        start = time.perf_counter()
        batch = simulate_batch(scenario, runs=monte_carlo_runs, seed=seed, settle=settle,
                               progress=_ticker(progress, what))
        wall = time.perf_counter() - start
        progress(f"{what}: done in {wall:.1f} s")
        mc[law] = {
            "runs": monte_carlo_runs, "seed": seed, "steps": n, "duration": n * scenario.plant.dt,
            "uncertainty": scenario.plant.uncertainty, "settle": batch.settle,
            "wall_time": wall, "summary": batch.summary(),
            "min_total_variation": float(np.min(batch.total_variation)),
            "rms_error": batch.rms_error, "total_variation": batch.total_variation,
        }
    return Study(runs=all_runs, sources=sources, metrics=measured, disturbance=disturbance,
                 monte_carlo=mc, eq30_gain=_eq30_gain())


# -- claims ---------------------------------------------------------------------------------


def _seg(m: Metrics, t: float, tolerance: float = 0.1):
    """The step response of the segment starting nearest t, within ``tolerance`` [s] (a run
    read back from a bag may start a step or so late)."""
    step = min(m.steps, key=lambda x: abs(x.time - t))
    if abs(step.time - t) > tolerance:
        raise ValueError(f"no step of the reference near t = {t:g} s (segments start at "
                         + ", ".join(f"{x.time:g}" for x in m.steps) + " s)")
    return step


def _f(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, without exponent where readable."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if x == 0.0:
        return "0"
    if 1e-3 <= abs(x) < 1e5:
        decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(x)))))
        return f"{x:.{decimals}f}"
    return f"{x:.{digits - 1}e}"


def _verdict(ok: bool, partly: bool = False) -> str:
    return "holds" if ok else ("partly" if partly else "does not hold")


def claims(st: Study) -> list[Claim]:
    """Every claim of the paper that a run can check, with our number and a verdict."""
    m = st.metrics
    cs, ss, cst, sst = (m[n] for n in ("csmc_sines", "sta_sines", "csmc_steps", "sta_steps"))
    out = []
    add = lambda *a: out.append(Claim(*a))  # noqa: E731

    # Fig. 4: tracking after a few seconds.
    c0 = _seg(cs, 0.0)
    ok = c0.settling_time <= 10.0
    add("Fig. 4", "CSMC: desired and actual angle match after a few seconds (sines, q0 = 1 rad)",
        f"|e| ≤ {_f(cs.e_tolerance)} rad ({_f(cs.e_tolerance * _DEG)}°) for good from "
        f"t = {_f(c0.settling_time)} s; RMS e over t ≥ {_f(cs.settle)} s = "
        f"{_f(cs.rms_error * 1e3)} mrad", _verdict(ok),
        "rule: settled within 10 s. The reaching phase takes "
        f"{_f(c0.reaching_time)} s (s0 = {_f(c0.s0)} rad/s), then e decays as e^(−λt) on s = 0.")

    # Figs. 5-7: CSMC chattering in velocity, ΔP, torque.
    relay = 2.0 * st.runs["csmc_sines"].parameters.get("pam_arm_controller", {}).get(
        "csmc.gain", 1.0) / preset("paper").b
    ok = cs.total_variation > 50.0 * ss.total_variation and cs.high_frequency_rms > 10.0
    add("Figs. 5-7", "CSMC: the velocity oscillates, ΔP and torque chatter heavily; the "
        "command cannot be implemented",
        f"ΔP: total variation {_f(cs.total_variation)} kPa/s, {_f(cs.high_frequency_rms)} kPa "
        f"RMS above {_f(cs.cutoff)} Hz (a relay flip is 2k/b = {_f(relay)} kPa); torque "
        f"{_f(cs.torque_total_variation)} N·m/s; q̇ {_f(cs.velocity_high_frequency_rms * 1e3)} "
        f"mrad/s RMS above {_f(cs.cutoff)} Hz", _verdict(ok),
        "rule: more than 50× the STA's total variation and > 10 kPa RMS above the cut-off. "
        f"The velocity ripple is real but small ({_f(cs.velocity_high_frequency_rms * 1e3)} "
        "mrad/s): the arm's inertia integrates the relay; it shows in the zoom of "
        "fig05_10_velocity_sines.png, not at the paper's scale.")

    # Fig. 9: STA faster.
    s0 = _seg(ss, 0.0)
    ok = s0.settling_time < c0.settling_time
    add("Fig. 9", "STA: the angle response is faster than with CSMC",
        f"|e| ≤ {_f(ss.e_tolerance)} rad from t = {_f(s0.settling_time)} s (CSMC "
        f"{_f(c0.settling_time)} s); s first reaches |s| ≤ {_f(ss.s_threshold)} at "
        f"{_f(s0.reaching_time)} s (CSMC {_f(c0.reaching_time)} s)", _verdict(ok),
        f"rule: the error settles earlier. At the start |s0| = {_f(abs(s0.s0))} rad/s, so the "
        f"STA's proportional term λ√|s0| = {_f(2.0 * math.sqrt(abs(s0.s0)))} rad/s² beats the "
        "relay's k = 1.")

    # Figs. 10-12: no chattering with STA.
    ratio = cs.total_variation / ss.total_variation
    ok = ratio > 50.0
    add("Figs. 10-12", "STA: no chattering in velocity, ΔP or torque",
        f"ΔP total variation {_f(ss.total_variation)} kPa/s (1/{_f(ratio)} of CSMC's), "
        f"{_f(ss.high_frequency_rms)} kPa RMS above {_f(ss.cutoff)} Hz (CSMC "
        f"{_f(cs.high_frequency_rms)}); torque {_f(ss.torque_total_variation)} N·m/s",
        _verdict(ok), "rule: total variation below 1/50 of the CSMC's. The sign function sits "
        "under the integral (eq. 29), so ΔP is continuous.")

    # Abstract / conclusions: lower tracking error.
    ok = ss.rms_error < cs.rms_error
    add("Abstract, §5", "STA: lower tracking error than CSMC",
        f"RMS e over t ≥ {_f(ss.settle)} s: STA {_f(ss.rms_error * 1e3)} mrad, CSMC "
        f"{_f(cs.rms_error * 1e3)} mrad; max |e|: {_f(ss.max_error * 1e3)} vs "
        f"{_f(cs.max_error * 1e3)} mrad", _verdict(ok),
        "rule: smaller RMS. The relay leaves s in a band of ≈ k·dt around 0, the STA drives "
        "s to ≈ 0 (second-order sliding, |s| ~ dt²).")

    # Figs. 13 and 19: high overshoot.
    c1, s1 = _seg(cst, 20.0), _seg(sst, 20.0)
    for fig, law, step, first in (("Fig. 13", "CSMC", c1, _seg(cst, 0.0)),
                                  ("Fig. 19", "STA", s1, _seg(sst, 0.0))):
        ok = step.overshoot_percent >= 10.0
        add(fig, f"{law}: follows the steps with high overshoot",
            f"overshoot {_f(step.overshoot_percent)} % of the 100° step "
            f"({_f(step.overshoot * _DEG)}°), {_f(first.overshoot_percent)} % after the start "
            f"({_f(first.overshoot * _DEG)}°)", _verdict(ok),
            "rule: ≥ 10 % is 'high'. On s = 0 the error obeys ė = −λe and decays without "
            "overshoot; only the reaching phase (CSMC) or the twisting around s = 0 (STA) can "
            "overshoot. The paper does not give its surface slope λ (ERRATA: λ = 1 assumed), "
            "which the overshoot depends on.")

    # Fig. 17: starts at e = 1.
    e0 = float(st.runs["csmc_steps"].e[0])
    add("Fig. 17", "the phase plane starts at e = 1, ė = 0",
        f"e(0) = {_f(e0)} rad, ė(0) = {_f(float(st.runs['csmc_steps'].e_dot[0]))} rad/s",
        _verdict(abs(e0 - 1.0) < 0.05),
        "q0 = 1 rad (57.2958°) and a first level of 50° give e(0) = 1 − 0.8727 = 0.127 rad: "
        "the text and the settings cannot both hold; we follow the settings (ERRATA).")

    # Fig. 17: reaching, then sliding with chattering.
    ok = c1.surface_overshoot <= 2.0 * cst.s_threshold and cs.high_frequency_rms > 10.0
    add("Fig. 17", "CSMC: a reaching phase, then the state slides along s = 0 to the origin, "
        "chattering",
        f"after the 100° step s crosses 0 at {_f(c1.reaching_time)} s and then stays within "
        f"±{_f(c1.surface_overshoot)} rad/s of it (the relay's band)", _verdict(ok),
        "rule: once reached, s stays within 2× the reaching threshold.")

    # Fig. 18: reaching ≈ 3 s.
    c_first = _seg(cst, 0.0)
    ok = 2.0 <= c1.reaching_time <= 4.0
    # Mean of ṡ over the reaching phase is −s0/T; eq. 26 then gives the mean Δf.
    mean_df = -c1.s0 / c1.reaching_time + math.copysign(1.0, c1.s0)
    add("Fig. 18", "CSMC: s jumps at each step and reaches zero after about three seconds",
        f"after the 100° step (s0 = {_f(c1.s0)} rad/s): {_f(c1.reaching_time)} s; after the "
        f"start (s0 = {_f(c_first.s0)} rad/s): {_f(c_first.reaching_time)} s", _verdict(ok),
        "rule: 2-4 s after the 100° step. In the reaching phase ṡ = Δf − k sign(s) (eq. 26), "
        f"so T = |s0|/(k − sign(s0)·mean Δf), mean Δf = {_f(mean_df)} rad/s² here; the first "
        "segment "
        "starts from e = 0.127 rad (not 1), hence its short reaching.")

    # Fig. 24: STA ≈ 4 s, one second more.
    later = s1.surface_settling_time - c1.reaching_time
    first_faster = s1.reaching_time < c1.reaching_time
    ok = (not first_faster) and 0.5 <= later <= 1.5
    partly = s1.surface_settling_time > c1.reaching_time
    add("Fig. 24", "STA: s needs about four seconds to reach zero after the jump, one second "
        "more than CSMC",
        f"first |s| ≤ {_f(sst.s_threshold)} at {_f(s1.reaching_time)} s (CSMC "
        f"{_f(c1.reaching_time)} s); s overshoots to {_f(s1.surface_overshoot)} rad/s, twists "
        f"back and stays within ±{_f(sst.s_threshold)} from {_f(s1.surface_settling_time)} s, "
        f"{_f(later)} s after the CSMC", _verdict(ok, partly),
        "rule: holds if the STA is the slower to reach and 0.5-1.5 s slower; partly if only "
        "its settling on s = 0 is later. At the jump λ√|s0| = "
        f"{_f(2.0 * math.sqrt(abs(s1.s0)))} rad/s² exceeds k = 1, so the STA is the faster to "
        "reach s = 0; it then overshoots (the twisting of Fig. 2), and counting until |s| "
        "stays at zero it is later than the CSMC, by less than the paper's second.")

    # eq. 28: k = 1 > |Δf|.
    gravity = -preset("paper").positive[6]  # mgl/(ml² + I) [rad/s²]
    worst = max(d["max_abs"] for d in st.disturbance.values())
    where = max(st.disturbance, key=lambda n: st.disturbance[n]["max_abs"])
    add("eq. 28, §3", "k = 1 is enough to cancel the uncertainties (k > |Δf|)",
        f"max |Δf| along the four runs = {_f(worst)} rad/s² ({where}); per run: "
        + ", ".join(f"{n} {_f(d['max_abs'])}" for n, d in st.disturbance.items()),
        _verdict(worst < 1.0),
        "rule: max |Δf| < k. Δf = 0.05·f0 here (all δ +5 %), dominated by 0.05·δ7 cos q "
        f"(≤ {_f(0.05 * gravity)} rad/s² at |cos q| = 1); the margin is small: an arm working "
        f"near q = 0 or π with {_f(100 / gravity)} % error in δ7 would break eq. 28.")

    # k > 1 → more chattering.
    if K2 in m:
        k2 = m[K2]
        ok = k2.total_variation > cs.total_variation
        add("§3", "choosing k > 1 causes more chattering in the control action",
            f"k = 2: ΔP total variation {_f(k2.total_variation)} kPa/s "
            f"({_f(k2.total_variation / cs.total_variation)}× k = 1), "
            f"{_f(k2.high_frequency_rms)} kPa RMS above {_f(k2.cutoff)} Hz (k = 1: "
            f"{_f(cs.high_frequency_rms)}); RMS e {_f(k2.rms_error * 1e3)} mrad (k = 1: "
            f"{_f(cs.rms_error * 1e3)})", _verdict(ok),
            "rule: larger total variation. Each flip is 2k/b, twice as large, and the tracking "
            "does not improve.")

    # eq. 30.
    cond = sta_conditions(SuperTwisting(2.0, 1.0, 0.5), warn=False)
    phi = max(st.disturbance[n]["phi"] for n in ("sta_sines", "sta_steps"))
    phi_sines = st.disturbance["sta_sines"]["phi"]
    add("eq. 30, §3", "λ² ≥ 4ΦΓM(W+Φ)/(Γm²Γm(W−Φ)) = 3.6885 ⇒ λ ≥ 1.9205, so λ = 2",
        f"the printed formula gives {_f(cond.lambda_squared_min, 5)} ⇒ λ ≥ "
        f"{_f(cond.lambda_min, 4)}; λ = 2 gives λ² = 4",
        _verdict(cond.lambda_ok),
        "3.6885 = 4ΦΓM²/Γm⁴, an arithmetic slip (ERRATA): λ = 2 breaks the paper's own "
        "sufficient condition. Sufficient, not necessary: see the next row and the eq. 30 "
        "section.")
    sta1 = m.get(STA_BOUND[1])
    extra = ""
    if sta1 is not None:
        b1 = _seg(sta1, 20.0)
        extra = (f"; with λ = {_f(st.eq30_gain)} (meets the bound): first reach "
                 f"{_f(b1.reaching_time)} s, settled {_f(b1.surface_settling_time)} s, RMS e "
                 f"(sines) {_f(m[STA_BOUND[0]].rms_error * 1e3)} mrad")
    converged = (not math.isnan(s1.surface_settling_time)) and ss.rms_error < 1e-3
    add("eq. 30, §3", "(what the loop does anyway with λ = 2)",
        f"STA converges: RMS e (sines) {_f(ss.rms_error * 1e3)} mrad; after the 100° step s "
        f"is at zero for good from {_f(s1.surface_settling_time)} s" + extra,
        _verdict(converged),
        "rule: s settles and RMS e < 1 mrad. The true bound on φ = dΔf/dt is not Φ = 0.5: "
        f"along the STA runs max |dΔf/dt| = {_f(phi_sines)} (sines) and "
        f"{_f(st.disturbance['sta_steps']['phi'])} rad/s³ (steps), so with γ = 1 exactly even "
        f"W > Φ fails on the steps (W = 1 < {_f(phi)}); the bounds are conservative enough "
        "that the loop converges anyway.")
    add("eq. 30, §3", "W > Φ/Γm = 0.5556, so W = 1",
        f"Φ/Γm = {_f(cond.W_min, 4)} with the paper's Φ = 0.5; with the measured Φ: "
        f"{_f(phi_sines / 0.9)} (sines), {_f(phi / 0.9)} (steps)",
        _verdict(cond.W_ok and phi / 0.9 < 1.0, partly=cond.W_ok),
        "rule: holds for the assumed and the measured Φ; partly if only for the assumed one.")

    # ΔP beyond P0.
    peak = max(m[n].peak_delta_p for n in NAMES)
    over = {n: m[n].over_p0 for n in NAMES}
    add("Figs. 6, 11, 15, 21; ERRATA", "ΔP is a pressure difference the muscles can make "
        "(each muscle at P0 ∓ ΔP ≥ 0; the paper sets no limit)",
        f"peak |ΔP| {_f(peak)} kPa; time with |ΔP| > P0 = {_f(P0)} kPa: "
        + ", ".join(f"{n} {_f(v)} s of {_f(m[n].duration)} s" for n, v in over.items()),
        _verdict(peak <= P0),
        "rule: |ΔP| ≤ P0. Holding the arm against gravity alone takes |ΔP| = "
        f"{_f(-preset('paper').positive[6] / preset('paper').b)}·|cos q| kPa (δ7/b), more than "
        f"P0 whenever |cos q| > {_f(P0 * preset('paper').b / -preset('paper').positive[6])}: "
        "one muscle would need a negative absolute pressure for "
        "most of each run. Physically impossible; a faithful reproduction keeps the limit off "
        "(plant parameter delta_p_limit) and reports it.")

    # Monte Carlo: robustness of the comparison.
    if st.monte_carlo:
        c, s = st.monte_carlo["csmc"], st.monte_carlo["sta"]
        ok = (s["summary"]["total_variation"]["max"] * 50.0 < c["min_total_variation"]
              and s["summary"]["rms_error"]["max"] < c["summary"]["rms_error"]["median"])
        add("Abstract", "the comparison holds under parameter uncertainty",
            f"{c['runs']} runs per law, each δ_i drawn within ±{100 * c['uncertainty']:g} %: "
            f"worst STA total variation {_f(s['summary']['total_variation']['max'])} kPa/s vs "
            f"best CSMC {_f(c['min_total_variation'])}; worst STA RMS e "
            f"{_f(s['summary']['rms_error']['max'] * 1e3)} mrad vs median CSMC "
            f"{_f(c['summary']['rms_error']['median'] * 1e3)}", _verdict(ok),
            "rule: in every draw the STA chatters < 1/50 as much, and its worst RMS error is "
            "below the CSMC's median.")
    return out


# -- figures --------------------------------------------------------------------------------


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


def _save(fig: Figure, path: Path) -> Path:
    for ax in fig.axes:
        ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=100)
    return path


def _pair(st: Study, profile: str) -> list[tuple[str, Run, Metrics]]:
    return [(_LABEL[law], st.runs[f"{law}_{profile}"], st.metrics[f"{law}_{profile}"])
            for law in ("csmc", "sta")]


def _angle(st: Study, profile: str, figs: str, folder: Path, stem: str) -> Path:
    fig, ax = _figure(f"Figs. {figs}: angle, {profile} — q vs q_d (top) and tracking error "
                      "|e| (bottom)")
    for col, (label, run, m) in enumerate(_pair(st, profile)):
        ax[0, col].plot(run.t, np.asarray(run.q_d) * _DEG, "k--", lw=1.2, label="q_d")
        ax[0, col].plot(run.t, np.asarray(run.q) * _DEG, "C0", lw=1.0, label="q")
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
    return _save(fig, folder / f"{stem}.png")


def _zoomed(st: Study, profile: str, figs: str, folder: Path, stem: str, what: str, unit: str,
            values: Callable[[Run], np.ndarray], limits: bool = False,
            desired: Callable[[Run], np.ndarray] | None = None) -> Path:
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
    return _save(fig, folder / f"{stem}.png")


def _phase(st: Study, folder: Path) -> Path:
    fig, ax = _figure("Figs. 17, 23: phase plane e–ė, steps — whole run (top), near the "
                      "origin (bottom); s = 0 is ė = −λe")
    for col, (label, run, _) in enumerate(_pair(st, "steps")):
        lam = _parameters(run, "pam_arm_controller", "surface_slope", 1.0)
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
    return _save(fig, folder / "fig17_23_phase_steps.png")


def _surface(st: Study, folder: Path) -> Path:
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
    return _save(fig, folder / "fig18_24_surface_steps.png")


def _torque(run: Run) -> np.ndarray:
    return np.asarray(run.tau)


def _extras_figure(st: Study, folder: Path) -> Path | None:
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
               f"{_f(st.metrics[name].total_variation)} kPa/s")
    a.set_xlabel("t [s]")
    a.set_ylabel("ΔP [kPa]")
    a.set_title("CSMC ΔP, sines, zoom on 50-50.1 s")
    a.legend(loc="best", fontsize=8)
    w = _window(st.runs["sta_steps"], 19.5, 6.0)
    for name, label in (("sta_steps", "λ = 2 (paper)"),
                        (STA_BOUND[1], f"λ = {_f(st.eq30_gain)} (eq. 30)"),
                        ("csmc_steps", "CSMC, k = 1")):
        run = st.runs[name]
        b.plot(run.t[w], run.s[w], lw=1.2, label=label)
    b.axhline(0.0, color="k", lw=0.8)
    b.set_xlabel("t [s]")
    b.set_ylabel("s [rad/s]")
    b.set_title("s after the 100° step at 20 s")
    b.legend(loc="best", fontsize=8)
    return _save(fig, folder / "extra_gains.png")


def _monte_carlo_figure(st: Study, folder: Path) -> Path | None:
    if not st.monte_carlo:
        return None
    fig = Figure(figsize=(13.0, 4.2), dpi=100, layout="constrained")
    a, b = fig.subplots(1, 2)
    mc = st.monte_carlo
    fig.suptitle(f"Monte Carlo, sines: {mc['csmc']['runs']} runs per law, each δ_i within "
                 f"±{100 * mc['csmc']['uncertainty']:g} %", fontsize=13)
    for ax, key in ((a, "rms_error"), (b, "total_variation")):
        logs = {law: np.log10(np.maximum(np.asarray(mc[law][key]), 1e-300))
                for law in ("csmc", "sta")}
        bins = np.histogram_bin_edges(np.concatenate(list(logs.values())), bins=80)
        for law, values in logs.items():
            ax.hist(values, bins=bins, alpha=0.7, label=_LABEL[law])
    a.set_xlabel(f"log10 RMS e over t ≥ {mc['csmc']['settle']:g} s [rad]")
    b.set_xlabel("log10 total variation of ΔP [kPa/s]")
    for ax in (a, b):
        ax.set_ylabel("runs")
        ax.legend()
    return _save(fig, folder / "monte_carlo.png")


def figures(st: Study, folder: Path) -> list[Path]:
    """PNG figures like the paper's Figs. 4-24, CSMC (left) beside STA (right)."""
    dp = lambda run: np.asarray(run.delta_p)  # noqa: E731
    out = [
        _angle(st, "sines", "4, 9", folder, "fig04_09_angle_sines"),
        _zoomed(st, "sines", "5, 10", folder, "fig05_10_velocity_sines", "velocity q̇", "rad/s",
                lambda r: np.asarray(r.qdot), desired=lambda r: np.asarray(r.qdot_d)),
        _zoomed(st, "sines", "6, 11", folder, "fig06_11_delta_p_sines", "ΔP", "kPa", dp,
                limits=True),
        _zoomed(st, "sines", "7, 12", folder, "fig07_12_torque_sines", "torque τ", "N·m",
                _torque),
        _angle(st, "steps", "13, 19", folder, "fig13_19_angle_steps"),
        _zoomed(st, "steps", "14, 20", folder, "fig14_20_velocity_steps", "velocity q̇",
                "rad/s", lambda r: np.asarray(r.qdot)),
        _zoomed(st, "steps", "15, 21", folder, "fig15_21_delta_p_steps", "ΔP", "kPa", dp,
                limits=True),
        _zoomed(st, "steps", "16, 22", folder, "fig16_22_torque_steps", "torque τ", "N·m",
                _torque),
        _phase(st, folder),
        _surface(st, folder),
    ]
    out += [p for p in (_extras_figure(st, folder), _monte_carlo_figure(st, folder)) if p]
    return out


# -- report ---------------------------------------------------------------------------------


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |"
              for row in rows]
    return "\n".join(lines)


def _metrics_rows(st: Study) -> list[list[str]]:
    rows = []
    for name, m in st.metrics.items():
        steps = "; ".join(
            f"{_f(s.time)} s: {_f(s.reaching_time)} / {_f(s.surface_settling_time)}"
            for s in m.steps)
        overshoot = "; ".join(_f(s.overshoot_percent) for s in m.steps
                              if not math.isnan(s.overshoot))
        rows.append([
            name, _f(m.rms_error * 1e3), _f(m.max_error * 1e3), _f(m.total_variation),
            _f(m.high_frequency_rms), _f(m.peak_delta_p), _f(m.over_p0), steps,
            overshoot or "—",
        ])
    return rows


def _settings(st: Study) -> list[str]:
    run = st.runs["csmc_sines"]
    p = run.parameters or {}
    sim, ctl = p.get("pam_arm_sim", {}), p.get("pam_arm_controller", {})
    m = st.metrics["csmc_sines"]
    return [
        f"- plant: model `{sim.get('model', 'paper')}` (Table 3), uncertainty "
        f"{sim.get('uncertainty', 0.05)} (every δ_i × 1.05), dt = {sim.get('dt', 0.001)} s, "
        f"q0 = {sim.get('initial_position', 1.0)} rad, q̇0 = {sim.get('initial_velocity', 0.0)}, "
        f"no ΔP limit (delta_p_limit = {sim.get('delta_p_limit', 0.0)})",
        f"- controller: surface slope λ = {ctl.get('surface_slope', 1.0)} (eq. 19; not given "
        f"by the paper), CSMC k = {ctl.get('csmc.gain', 1.0)}, STA λ = {ctl.get('sta.gain', 2.0)}, "
        f"W = {ctl.get('sta.integral_gain', 1.0)}, ρ = {ctl.get('sta.exponent', 0.5)}; the "
        "controller cancels the nominal f0",
        f"- metrics (`pam_arm_sim/metrics.py`): tracking over t ≥ {m.settle:g} s; chattering "
        f"index = total variation of ΔP per second over the whole run, and the RMS of ΔP above "
        f"{m.cutoff:g} Hz; reaching = first |s| ≤ {m.s_threshold:g} rad/s after a step, "
        f"settled = from then on |s| ≤ {m.s_threshold:g} until the next step; |e| settled = "
        f"≤ {m.e_tolerance:g} rad",
        "- sources: " + ", ".join(f"{n} {src}" for n, src in st.sources.items()),
    ]


def _markdown(st: Study, found: list[Claim], pictures: list[Path], wall: float) -> str:
    holds = sum(c.verdict == "holds" for c in found)
    lines = [
        "# The paper reproduced",
        "",
        "\"Second Order Sliding Mode Controller Design for Pneumatic Artificial Muscle\", "
        "section 4, rerun with the project's own model (eq. 14-15 with Table 3, corrected as "
        "`paper/ERRATA.md` says), laws (eq. 23-26, 29) and references (eq. 32, steps). Written "
        f"by `pam_arm_sim.report.reproduce` in {wall:.0f} s.",
        "",
        "## Settings",
        "",
        *_settings(st),
        "",
        "## Metrics",
        "",
        "Reaching / settled: seconds after each segment's start (the run's start, then each "
        "step) until |s| first falls below the threshold / stays below it. Overshoot in % of "
        "the move, per segment with a constant reference.",
        "",
        _table(["run", "RMS e [mrad]", "max e [mrad]", "ΔP total variation [kPa/s]",
                "ΔP RMS > cut-off [kPa]", "peak \\|ΔP\\| [kPa]", "\\|ΔP\\| > P0 [s]",
                "reaching / settled [s]", "overshoot [%]"], _metrics_rows(st)),
        "",
        f"## Claims of the paper ({holds} of {len(found)} hold)",
        "",
        _table(["where", "the paper says", "we measure", "verdict", "why"],
               [[c.where, c.claim, c.ours, f"**{c.verdict}**", c.why] for c in found]),
        "",
    ]
    if st.monte_carlo:
        rows = []
        for law, mc in st.monte_carlo.items():
            s = mc["summary"]
            for key, unit, scale in (("rms_error", "mrad", 1e3), ("max_error", "mrad", 1e3),
                                     ("total_variation", "kPa/s", 1.0),
                                     ("peak_delta_p", "kPa", 1.0), ("over_p0", "s", 1.0)):
                rows.append([_LABEL[law], f"{key} [{unit}]", _f(s[key]["median"] * scale),
                             _f(s[key]["p95"] * scale), _f(s[key]["max"] * scale)])
        mc0 = st.monte_carlo["csmc"]
        lines += [
            "## Monte Carlo",
            "",
            f"The sines for {mc0['duration']:g} s, {mc0['runs']} runs per law with "
            f"`simulate_batch`: each of the eight δ_i of the true plant drawn independently "
            f"and uniformly within ±{100 * mc0['uncertainty']:g} % of Table 3 (seed "
            f"{mc0['seed']}); the controller cancels the nominal f0. Wall time: "
            + ", ".join(f"{_LABEL[k]} {v['wall_time']:.1f} s" for k, v in
                        st.monte_carlo.items()) + ".",
            "",
            _table(["law", "metric", "median", "p95", "max"], rows),
            "",
        ]
    cond = sta_conditions(SuperTwisting(2.0, 1.0, 0.5), warn=False)
    lines += [
        "## Eq. 30 and what the loop does anyway",
        "",
        f"With Φ = 0.5, Γm = 0.9, ΓM = 1.1, W = 1 the printed condition asks for λ² ≥ "
        f"{cond.lambda_squared_min:.4f} (λ ≥ {cond.lambda_min:.4f}); the paper computes 3.6885 "
        "and picks λ = 2, which breaks it. `sta_conditions` says: "
        f"{cond.explain(SuperTwisting(2.0, 1.0, 0.5))}.",
        "The conditions are sufficient, not necessary, and Φ itself is a guess: here φ = "
        "dΔf/dt (eq. 31) is measured along the runs "
        "(`metrics.disturbance`, within a column of Table 3; where q̇ changes sign Δf also jumps "
        "by up to "
        f"{_f(max(d['jump'] for d in st.disturbance.values()))} rad/s², a small discontinuity "
        "that the Lipschitz assumption of the STA does not cover):",
        "",
        _table(["run", "max \\|Δf\\| [rad/s²]", "max \\|dΔf/dt\\| [rad/s³]",
                "largest jump of Δf at q̇ = 0 [rad/s²]"],
               [[n, _f(d["max_abs"]), _f(d["phi"]), _f(d["jump"])]
                for n, d in st.disturbance.items()]),
        "",
    ]
    if STA_BOUND[1] in st.metrics:
        a, b = st.metrics["sta_steps"], st.metrics[STA_BOUND[1]]
        a1, b1 = _seg(a, 20.0), _seg(b, 20.0)
        lines += [
            f"With λ = 2 the loop converges anyway. With λ = {_f(st.eq30_gain)}, which meets "
            f"the bound, s after the 100° step first reaches zero at {_f(b1.reaching_time)} s "
            f"(λ = 2: {_f(a1.reaching_time)} s), overshoots to {_f(b1.surface_overshoot)} rad/s "
            f"({_f(a1.surface_overshoot)}) and is at zero for good from "
            f"{_f(b1.surface_settling_time)} s ({_f(a1.surface_settling_time)}); the price is a "
            f"busier command: total variation {_f(b.total_variation)} kPa/s on the steps "
            f"({_f(a.total_variation)}) and {_f(st.metrics[STA_BOUND[0]].total_variation)} on "
            f"the sines ({_f(st.metrics['sta_sines'].total_variation)}). See `extra_gains.png`.",
            "",
        ]
    lines += [
        "## Departures from the printed paper",
        "",
        "- ERRATA.md, applied: δ6 with b3b + b3t; eq. 9 as P_b = P0b − ΔP; Table 3 computed "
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
        f"{_f(max(d['max_abs'] for d in st.disturbance.values()))} rad/s² here).",
        "",
        "## Figures",
        "",
        "CSMC on the left, STA on the right, same vertical scale. Zooms show 0.2 s so that "
        "single relay flips (1 ms steps) are visible.",
        "",
    ]
    lines += [f"![{p.stem}]({p.name})\n" for p in pictures]
    lines.append("")
    return "\n".join(lines)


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
              monte_carlo_duration: float | None = None, delays=True) -> Path:
    """Reproduce section 4 of the paper and write the report folder ``output``.

    Parameters
    ----------
    output : pathlib.Path
        Folder to write (created if missing; the report's own files are overwritten):
        ``report.md``, ``metrics.json`` and the PNG figures.
    runs : dict of str to Run, optional
        The paper's runs already made, by :data:`NAMES` (e.g. read back from bags); the
        missing ones are simulated with ``simulate.PAPER_SCENARIOS``.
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
    delays : bool or pam_arm_sim.delay_study.DelayStudy
        Add the section on a transport delay of ΔP (about 20 s of runs), or take it made.

    Returns
    -------
    pathlib.Path
        ``output / "report.md"``.
    """
    progress = progress or _quiet
    start = time.perf_counter()
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    st = study(runs, progress, monte_carlo_runs, seed, extras, monte_carlo_duration)
    found = claims(st)
    pictures = []
    if draw:
        progress("drawing the figures")
        pictures = figures(st, output)
    # -- the delay study (issue 5): a section of its own, see pam_arm_sim.delay_study --
    delay_lines, delay_document = [], None
    if delays:
        from pam_arm_sim import delay_study

        undelayed = {n: r for n, r in st.runs.items() if st.sources.get(n) == "simulated"}
        delay = delays if isinstance(delays, delay_study.DelayStudy) else delay_study.study(
            progress=progress, given=undelayed)
        picture = delay_study.figure(delay, output).name if draw else None
        delay_lines, delay_document = delay_study.markdown(delay, picture), delay.to_dict()
    wall = time.perf_counter() - start
    document = {
        "scenarios": {name: {"source": st.sources[name], "metrics": m.to_dict(),
                             "parameters": st.runs[name].parameters}
                      for name, m in st.metrics.items()},
        "disturbance": st.disturbance,
        "eq30": {**asdict(sta_conditions(SuperTwisting(2.0, 1.0, 0.5), warn=False)),
                 "extra_gain": st.eq30_gain},
        "monte_carlo": {law: {k: v for k, v in mc.items()
                              if k not in ("rms_error", "total_variation")}
                        for law, mc in st.monte_carlo.items()},
        "claims": [asdict(c) for c in found],
        "wall_time": wall,
    }
    if delay_document is not None:
        document["delay_study"] = delay_document
    (output / "metrics.json").write_text(json.dumps(_clean(document), indent=2,
                                                    ensure_ascii=False) + "\n")
    report = output / "report.md"
    report.write_text(_markdown(st, found, pictures, wall) + "\n".join(delay_lines))
    progress(f"report written to {report} in {wall:.0f} s")
    return report
