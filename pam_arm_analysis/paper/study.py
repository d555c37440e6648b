"""The runs the report rests on, and what is measured on them. No ROS here.

:func:`study` runs (or takes) the paper's four runs of section 4, a few runs that test its
side remarks (k = 2, the λ that eq. 30 really asks for) and a Monte Carlo study, and measures
them all with :mod:`pam_arm_analysis.loop.metrics`; the claims, the figures and the report read the
:class:`Study` it returns.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pam_arm_analysis.formatting import Progress, quiet, ticker
from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.metrics import Metrics, StepResponse
from pam_arm_analysis.loop.scenarios import PAPER_SCENARIOS, Scenario
from pam_arm_analysis.loop.simulate import Run, simulate, simulate_batch
from pam_arm_common.names import CONTROLLER_NODE, PAPER_LAWS, PLANT_NODE, run_name
from pam_arm_control.conditions import StaConditions, sta_conditions
from pam_arm_control.law import SuperTwisting
from pam_arm_sim.model import BatchModel, preset

__all__ = ["study", "Study", "NAMES", "MONTE_CARLO_RUNS", "K2", "STA_BOUND", "paper_sta",
           "eq30", "parameter", "segment"]

#: Names of the paper's four runs, as :attr:`Scenario.name`.
NAMES = tuple(s.name for s in PAPER_SCENARIOS)
#: Monte Carlo runs per law of :func:`study` (about 10 s per law on two cores).
MONTE_CARLO_RUNS = 200
#: Extra runs: the paper's side remarks (section 3) put to the test.
K2 = "csmc_sines_k2"
STA_BOUND = ("sta_sines_eq30", "sta_steps_eq30")


def _scenarios() -> dict[str, Scenario]:
    return {s.name: s for s in PAPER_SCENARIOS}


def paper_sta() -> SuperTwisting:
    """The STA of the paper's runs (section 4): λ = 2, W = 1, ρ = 0.5."""
    return SuperTwisting(2.0, 1.0, 0.5)


def eq30() -> StaConditions:
    """Eq. 30, as printed, for the paper's STA with its Φ, Γm and ΓM."""
    return sta_conditions(paper_sta(), warn=False)


def _eq30_gain() -> float:
    """The smallest λ (to 0.01) that eq. 30, as printed, accepts with the paper's Φ, Γm, ΓM
    and W = 1.
    """
    return math.ceil(eq30().lambda_min * 100.0) / 100.0


def _extra_scenarios() -> dict[str, Scenario]:
    lam = _eq30_gain()
    by_name = _scenarios()
    return {
        K2: by_name["csmc_sines"].with_parameters(controller={"csmc.gain": 2.0}),
        STA_BOUND[0]: by_name["sta_sines"].with_parameters(controller={"sta.gain": lam}),
        STA_BOUND[1]: by_name["sta_steps"].with_parameters(controller={"sta.gain": lam}),
    }


def _run(name: str, scenario: Scenario, progress: Progress) -> Run:
    """One simulated run, telling ``progress`` how far it is and when it is done."""
    start = time.perf_counter()
    run = simulate(scenario, progress=ticker(progress, name))
    progress(f"{name}: {len(run.t) * scenario.plant.dt:g} s simulated in "
             f"{time.perf_counter() - start:.1f} s")
    return run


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


def parameter(run: Run, node: str, name: str, default):
    """The parameter ``name`` of ``node`` that ``run`` was made with, or ``default`` (the
    node's own) when the run does not carry it (e.g. read back from a bag without them).
    """
    return (run.parameters or {}).get(node, {}).get(name, default)


def _disturbance(run: Run) -> dict:
    """Max |Δf|, max |dΔf/dt| (Φ of eq. 30) and the largest jump of Δf where q̇ changes sign,
    along a run, for the plant and controller models the run was made with.
    """
    nominal = preset(parameter(run, CONTROLLER_NODE, "model", "paper"))
    true = preset(parameter(run, PLANT_NODE, "model", "paper")).perturbed(
        parameter(run, PLANT_NODE, "uncertainty", 0.05))
    q, qdot, dp = (np.asarray(x, float) for x in (run.q, run.qdot, run.delta_p))
    # q̈ of the true plant at t_k, with the ΔP that acts from t_k on.
    qddot = BatchModel(true, np.ones((8, 1))).acceleration(q, qdot, dp)
    df, df_dot = metrics.disturbance(q, qdot, qddot, nominal, true)
    flips = np.nonzero(np.diff(qdot > 0.0))[0]
    jump = float(np.max(np.abs(df[flips + 1] - df[flips]))) if len(flips) else 0.0
    return {"max_abs": float(np.max(np.abs(df))), "phi": float(np.max(np.abs(df_dot))),
            "jump": jump}


def _monte_carlo(scenario: Scenario, runs: int, seed: int, duration: float | None,
                 progress: Progress) -> dict:
    """The Monte Carlo batch of one law on the sines (``duration`` [s], by default the
    scenario's), its summary and the per-run figures the histograms need.
    """
    if duration is not None:
        scenario = scenario.with_parameters(plant={"duration": duration})
    n = scenario.plant.steps
    settle = metrics.settled_from(scenario.plant.duration)
    what = (f"Monte Carlo {scenario.controller.law}, {runs} runs × "
            f"{n * scenario.plant.dt:g} s")
    start = time.perf_counter()
    batch = simulate_batch(scenario, runs=runs, seed=seed, settle=settle,
                           progress=ticker(progress, what))
    wall = time.perf_counter() - start
    progress(f"{what}: done in {wall:.1f} s")
    return {
        "runs": runs, "seed": seed, "steps": n, "duration": n * scenario.plant.dt,
        "uncertainty": scenario.plant.uncertainty, "settle": batch.settle,
        "wall_time": wall, "summary": batch.summary(),
        "min_total_variation": float(np.min(batch.total_variation)),
        "rms_error": batch.rms_error, "total_variation": batch.total_variation,
    }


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
    progress = progress or quiet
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
    mc = {law: _monte_carlo(scenarios[run_name(law, "sines")], monte_carlo_runs, seed,
                            monte_carlo_duration, progress)
          for law in (PAPER_LAWS if monte_carlo_runs else ())}
    return Study(runs=all_runs, sources=sources, metrics=measured, disturbance=disturbance,
                 monte_carlo=mc, eq30_gain=_eq30_gain())


def segment(m: Metrics, t: float, tolerance: float = 0.1) -> StepResponse:
    """The step response of the segment starting nearest t, within ``tolerance`` [s] (a run
    read back from a bag may start a step or so late).
    """
    step = min(m.steps, key=lambda x: abs(x.time - t))
    if abs(step.time - t) > tolerance:
        raise ValueError(f"no step of the reference near t = {t:g} s (segments start at "
                         + ", ".join(f"{x.time:g}" for x in m.steps) + " s)")
    return step

