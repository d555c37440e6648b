"""Which law on which rig: every law on the rig beyond the paper, scored on the truth. The
study; no ROS here.

The paper's laws assume an ideal actuator and a measured velocity. A rig has valves that
saturate, a pressure that lags the command, and an encoder instead of a tachometer
(:data:`~pam_arm_analysis.loop.scenarios.RIG_LEVELS`). This study runs every law of
:func:`law_variants` on each rig level, in the paper's scenarios and in a *feasible* one that
stays where the valves can hold the arm against gravity (:mod:`.workspace`), and scores each
run against the truth (the plant's q, not what the encoder says):

* **tracking**: RMS and max of e = q − q_d over t ≥ 10 s on the sines and over the last
  10 s of each level on the steps
  (:func:`~pam_arm_analysis.paper.studies.tracking.tracking_window`);
* **chattering**: the total variation of the command ΔP per second and the share of its
  power above 10 Hz (:mod:`pam_arm_analysis.loop.metrics`);
* **saturation**: the time the command is at or past the valves' limit;
* **windup**: the largest |z|/b while saturated, z the law's integral term (eq. 29's z for
  the super-twisting laws, 0 for the relay), in kPa so that it compares with the limit;
* **recovery**: after each saturated stretch (gaps under :data:`MERGE` joined), the time
  until |e| is back within :data:`E_TOLERANCE`; the worst of them, inf if it never is.

A Monte Carlo over δ draws and noise seeds repeats the feasible runs on the harshest rig.
:func:`verdict` then names, per rig level and scenario family, the law to run and why, by
the rule in its docstring.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from functools import partial

import numpy as np

from pam_arm_analysis.formatting import Progress, quiet
from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.loop.scenarios import RIG_CONTROLLER, RIG_LEVELS, Scenario
from pam_arm_analysis.loop.simulate import Run, draw_factors, simulate
from pam_arm_analysis.paper.studies.rig.workspace import LIMITS, feasible_band, feasible_scenario
from pam_arm_analysis.paper.studies.tracking import LOST, tracking_window
from pam_arm_analysis.sweeps.engine import Engine
from pam_arm_common.names import PROFILES
from pam_arm_sim.model import Model, preset
from pam_arm_sim.plant import PlantConfig

__all__ = ["E_TOLERANCE", "Score", "score", "Case", "run_case", "Result", "run", "verdict"]

#: |e| counted as recovered [rad] (0.57°).
E_TOLERANCE = 0.01
#: Saturated stretches closer than this are one [s].
MERGE = 0.05
#: The boundary layer φ [rad/s] of the CSMC variant: inside it the relay becomes k·s/φ, so
#: with k = 1 a disturbance of ~1 rad/s² (5 % of the gravity term) is held at |s| ≈ φ.
BOUNDARY_LAYER = 0.01
#: Draws of the Monte Carlo.
MONTE_CARLO_DRAWS = 8
#: The rig level of the Monte Carlo (the harshest).
MONTE_CARLO_LEVEL = "sensors"
#: The differentiator's L [rad/s²] tried with the super-twisting laws on the feasible
#: scenarios at the encoder level: too small and it cannot follow q̈, too large and it passes
#: the noise (its error grows as √(L·ε) for noise of size ε).
LIPSCHITZ_SCAN = (0.5, 1.0, 2.0, 5.0)
SCAN_LAWS = ("STA", "ASTA")


def law_variants(limit: float) -> dict[str, dict]:
    """The laws compared, by report name → controller parameters on top of the level's
    :data:`~pam_arm_analysis.loop.scenarios.RIG_CONTROLLER`, on a rig whose valves stop at
    ``limit`` [kPa] (0 = none). The conditioned laws are told that limit (their integral, and
    the ASTA's gain, stop winding up while the command saturates), the unconditioned ones
    not; without a limit they are the same, so the conditioned ones are left out. The CSMC
    has no integral: told the limit, it only clips what the valves would clip anyway.
    """
    variants = {
        "CSMC": {"law": "csmc"},
        "CSMC, boundary layer": {"law": "csmc", "csmc.boundary_layer": BOUNDARY_LAYER},
        "STA": {"law": "sta", "delta_p_limit": 0.0},
        "STA, conditioned": {"law": "sta", "delta_p_limit": limit},
        "ASTA": {"law": "asta", "delta_p_limit": 0.0},
        "ASTA, conditioned": {"law": "asta", "delta_p_limit": limit},
    }
    if not limit:
        del variants["STA, conditioned"], variants["ASTA, conditioned"]
    return variants


@dataclass(frozen=True)
class Score:
    """The figures of one run, scored on the truth (see the module docstring)."""

    rms_error: float  #: [rad]
    max_error: float  #: [rad]
    total_variation: float  #: of the command [kPa/s]
    high_frequency_share: float  #: of the command's power above 10 Hz [1]
    saturated: float  #: share of the run with the command at the limit [1]
    windup: float  #: largest |z|/b while saturated [kPa]; 0 when never saturated
    recovery: float  #: worst time back within E_TOLERANCE after saturation [s]; NaN if none
    finite: bool

    @property
    def lost(self) -> bool:
        return not (self.finite and self.rms_error <= LOST)


def score(run: Run, profile: str, limit: float, b: float) -> Score:
    """The :class:`Score` of a run of ``profile`` on valves that stop at ``limit`` [kPa]; b
    the controller's input gain (z/b is in kPa).
    """
    t = np.asarray(run.t)
    e = np.asarray(run.q) - np.asarray(run.q_d)
    dp = np.asarray(run.delta_p)
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(dp))):
        nan = math.nan
        return Score(nan, nan, nan, nan, nan, nan, nan, False)
    held = np.abs(e[tracking_window(run, profile)])
    rms, worst = float(np.sqrt(np.mean(held * held))), float(held.max())
    share = metrics.high_frequency_share(t, dp, settle=SETTLE)
    sat = (np.abs(dp) >= limit * (1.0 - 1e-12)) if limit else np.zeros(len(dp), bool)
    windup = float(np.max(np.abs(run.integral[sat])) / b) if sat.any() else 0.0
    return Score(rms, worst, metrics.total_variation_rate(t, dp), share,
                 float(np.mean(sat)), windup, _recovery(t, e, sat), True)


def _recovery(t: np.ndarray, e: np.ndarray, sat: np.ndarray) -> float:
    """The worst time from the end of a saturated stretch until |e| ≤ E_TOLERANCE (inf if
    never); NaN if no stretch ends before the run does.
    """
    dt = float(t[1] - t[0])
    gap = max(1, round(MERGE / dt))
    index = np.flatnonzero(sat)
    ends = index[np.append(np.diff(index) > gap, True)] if len(index) else index
    exits = ends[ends < len(e) - gap]  # the last sample of each stretch that ends in the run
    if not len(exits):
        return math.nan
    within = np.abs(e) <= E_TOLERANCE
    worst = 0.0
    for end in exits:
        back = np.flatnonzero(within[end + 1:])
        worst = max(worst, dt * (back[0] + 1) if len(back) else math.inf)
    return worst


@dataclass(frozen=True)
class Case:
    """One run of the study: where, which law, on which plant."""

    level: str  #: a key of RIG_LEVELS
    family: str  #: "paper" or "feasible"
    profile: str
    law: str  #: a key of law_variants
    draw: int = -1  #: Monte Carlo draw; -1 = the scenario's own plant (δ + 5 %), noise seed 0
    duration: float = 0.0  #: [s]; 0 = the scenario's own (100 s sines, 60 s steps)
    lipschitz: float = 0.0  #: the differentiator's L [rad/s²]; 0 = the level's own

    def scenario(self) -> Scenario:
        limit = RIG_LEVELS[self.level].get("delta_p_limit", 0.0)
        base = (Scenario.paper("csmc", self.profile) if self.family == "paper"
                else feasible_scenario(self.profile))
        plant = dict(RIG_LEVELS[self.level])
        if self.draw >= 0:
            plant["noise_seed"] = self.draw
        if self.duration:
            plant["duration"] = self.duration
        controller = {**RIG_CONTROLLER[self.level], **law_variants(limit)[self.law]}
        if self.lipschitz:
            controller["differentiator.lipschitz"] = self.lipschitz
        return base.with_parameters(plant=plant, controller=controller)


def _true_plant(model: Model, k: int, controller, plant) -> None:
    """Before the first step, a Monte Carlo draw's plant in place of the scenario's."""
    if k == 0:
        plant.set_model(model)


def _run_item(item: tuple):
    """:func:`run_case` of a (case, factors, keep) item, for the engine's workers."""
    return run_case(*item)


def run_case(case: Case, factors: np.ndarray | None = None, keep: bool = False):
    """Simulate ``case`` (with the δ scale ``factors`` of a Monte Carlo draw) and score it;
    returns (case, score, the Run if ``keep`` else None).
    """
    sc = case.scenario()
    on_step = None
    if factors is not None:
        nominal = preset(sc.plant.model)
        on_step = partial(_true_plant, replace(
            nominal, positive=tuple(np.multiply(nominal.positive, factors)),
            negative=tuple(np.multiply(nominal.negative, factors))))
    run = simulate(sc, on_step=on_step)
    b = preset(sc.controller.model).b
    return case, score(run, case.profile, sc.plant.delta_p_limit, b), (run if keep else None)


@dataclass
class Result:
    """Everything the report's rig section states."""

    bands: dict  #: limit [kPa] → (q_low, q_high) [rad]
    scores: dict  #: (level, family, profile, law) → Score (draw −1)
    monte_carlo: dict  #: (profile, law) → list of Scores over the draws
    scan: dict = field(default_factory=dict)  #: (law, L, profile) → Score, at "sensors"
    #: law → its Run of the feasible steps at TRACE_LEVEL
    traces: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def levels(self) -> list[str]:
        return list(dict.fromkeys(key[0] for key in self.scores))

    def laws(self, level: str) -> list[str]:
        return list(dict.fromkeys(key[3] for key in self.scores if key[0] == level))

    def get(self, level: str, family: str, profile: str, law: str) -> Score | None:
        return self.scores.get((level, family, profile, law))

    def to_dict(self) -> dict:
        return {
            "bands": {str(k): list(v) for k, v in self.bands.items()},
            "runs": [{**dict(zip(("level", "family", "profile", "law"), key)), **asdict(s),
                      "lost": s.lost} for key, s in self.scores.items()],
            "monte_carlo": [{"profile": p, "law": law, "draws": [asdict(s) for s in scores]}
                            for (p, law), scores in self.monte_carlo.items()],
            "lipschitz_scan": [{"law": law, "lipschitz": L, "profile": p, **asdict(s)}
                               for (law, L, p), s in self.scan.items()],
            "verdict": verdict(self),
            "wall_time": self.wall_time,
        }


#: The runs whose traces the figure shows: feasible steps on the lag level.
TRACE_LEVEL = "lag"


def _cases(levels, draws: int, monte_carlo_level: str, duration: float, laws) -> list[Case]:
    """Every case of the study: the deterministic table's (draw −1), then the draws."""
    out = []
    for level in levels:
        limit = RIG_LEVELS[level].get("delta_p_limit", 0.0)
        for law in (law for law in law_variants(limit) if laws is None or law in laws):
            for family in ("paper", "feasible"):
                for profile in PROFILES:
                    out.append(Case(level, family, profile, law, -1, duration))
            if level == monte_carlo_level:
                out += [Case(level, "feasible", "sines", law, d, duration) for d in range(draws)]
        if "velocity_source" in RIG_CONTROLLER[level]:
            out += [Case(level, "feasible", p, law, -1, duration, L) for law in SCAN_LAWS
                    if laws is None or law in laws for L in LIPSCHITZ_SCAN for p in PROFILES]
    return out


def run(levels=tuple(RIG_LEVELS), draws: int = MONTE_CARLO_DRAWS, seed: int = 0,
        workers: int | None = None, progress: Progress | None = None, *,
        monte_carlo_level: str = MONTE_CARLO_LEVEL, duration: float = 0.0,
        laws: tuple | None = None) -> Result:
    """Run the study on ``levels`` with ``draws`` Monte Carlo draws on ``monte_carlo_level``
    (δ from ``seed``, noise seed = the draw's index), on ``workers`` processes of the sweep's
    :class:`~pam_arm_analysis.sweeps.engine.Engine` (default: the CPU count); every run
    ``duration`` seconds long if given (tests), else its scenario's; the laws of
    :func:`law_variants` named in ``laws`` (default: all).
    """
    import time

    progress = progress or quiet
    start = time.perf_counter()
    factors = draw_factors(draws, PlantConfig().uncertainty, seed) if draws else None
    jobs = _cases(levels, draws, monte_carlo_level, duration, laws)
    result = Result({limit: feasible_band(limit) for limit in LIMITS}, {}, {})
    items = [(c, None if c.draw < 0 else factors[:, c.draw],
              c.draw < 0 and c.level == TRACE_LEVEL and c.family == "feasible"
              and c.profile == "steps") for c in jobs]
    finished = [0]

    def done(n: int) -> None:
        finished[0] += n
        if finished[0] % max(1, len(jobs) // 10) == 0 or finished[0] == len(jobs):
            progress(f"rig study: {finished[0]}/{len(jobs)} runs")

    with Engine(workers) as engine:  # results in the order of the cases, wherever they ran
        runs = engine.map(_run_item, items, done)
    for case, found, run in runs:
        if case.lipschitz:
            result.scan[(case.law, case.lipschitz, case.profile)] = found
        elif case.draw < 0:
            result.scores[(case.level, case.family, case.profile, case.law)] = found
        else:
            result.monte_carlo.setdefault((case.profile, case.law), []).append(found)
        if run is not None:
            result.traces[case.law] = run
    result.wall_time = time.perf_counter() - start
    return result


def verdict(st: Result) -> list[dict]:
    """Per rig level and scenario family, the law to run.

    Rule: among the laws that keep the arm (RMS e ≤ :data:`LOST` in both profiles of the
    family), the one with the smallest cost Σ_profiles (RMS e / best RMS e + TV / best TV),
    the bests taken over the laws that keep the arm: tracking and quiet valves weigh alike.
    No law keeps the arm: none, with the least-bad RMS e named.
    """
    out = []
    for level in st.levels():
        for family in ("paper", "feasible"):
            rows = {law: [st.get(level, family, p, law) for p in PROFILES]
                    for law in st.laws(level)}
            rows = {law: found for law, found in rows.items() if None not in found}
            if not rows:
                continue
            keep = {law: s for law, s in rows.items() if not any(x.lost for x in s)}
            if not keep:
                least = min(rows, key=lambda law: _nan_last(sum(x.rms_error for x in rows[law])))
                out.append({"level": level, "family": family, "law": None,
                            "least_bad": least, "cost": None, "runner_up": None})
                continue
            best_e = [min(s[i].rms_error for s in keep.values()) for i in range(len(PROFILES))]
            best_tv = [min(s[i].total_variation for s in keep.values())
                       for i in range(len(PROFILES))]
            cost = {law: sum(x.rms_error / max(be, 1e-15) + x.total_variation / max(bt, 1e-15)
                             for x, be, bt in zip(s, best_e, best_tv))
                    for law, s in keep.items()}
            ranked = sorted(cost, key=cost.get)
            out.append({"level": level, "family": family, "law": ranked[0],
                        "least_bad": None, "cost": cost,
                        "runner_up": ranked[1] if len(ranked) > 1 else None})
    return out


def _nan_last(x: float) -> float:
    return math.inf if math.isnan(x) else x
