"""The spec of a gain tuning (``pam-arm tune SPEC.yaml``), read and checked. No ROS here.

A tune spec is a sweep spec's runs (``scenario``, ``base``, ``draws``, ``spread``, ``seed``,
``metrics``: :func:`pam_arm_analysis.sweeps.sweep_spec.parse_runs`, the same keys and checks) with,
in place of the grid, the controller parameters to tune and their bounds, the cost, and the
optimizer's budget::

    scenario: {profile: steps, duration: 30.0, settle: 5.0}
    base:
      pam_arm_controller: {law: sta}
      pam_arm_sim: {delta_p_limit: 400.0}
    tune:                                   # pam_arm_controller:parameter: [low, high]
      pam_arm_controller:surface_slope: [0.2, 5.0]
      pam_arm_controller:sta.gain: [0.0, 10.0]
    draws: 8
    spread: 0.05
    seed: 0
    cost:
      weights: {rms_error: 1000.0, total_variation: 0.001, over_p0: 0.1}
      worst: 0.5                            # 0 = the mean over the draws, 1 = the worst draw
    optimizer: {maxiter: 20, popsize: 10, tol: 0.01}

A candidate's metric m is scored as (1 − worst)·mean_d m + worst·max_d m over its draws d
(the same draws for every candidate), and its cost is Σ_m weight_m · score_m: every metric is
better lower. Any controller parameter of type double that ``pam-arm simulate --set`` takes
can be tuned (the schema of ``ControllerConfig`` says which), each bound checked by it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from pam_arm_analysis.sweeps.sweep import metric_names
from pam_arm_analysis.sweeps.sweep_spec import (
    NODES,
    SweepSpec,
    check_point,
    check_value,
    fail,
    integer,
    number,
    parameter_key,
    parse_runs,
    read,
    require,
)
from pam_arm_common.names import CONTROLLER_NODE, LAWS
from pam_arm_common.schema import spec as schema_entry

__all__ = ["TuneSpec", "parse", "load", "score", "STATS", "DEFAULT_WEIGHTS"]

TOP_KEYS = ("scenario", "base", "tune", "draws", "spread", "seed", "metrics", "cost",
            "optimizer")
COST_KEYS = ("weights", "worst")
#: Weights by default, each in 1/(the metric's unit): 1 per mrad of RMS e, 1 per 1000 kPa/s
#: of ΔP's total variation, 1 per 10 s of |ΔP| > P0 (the valves saturated). Saturation weighs
#: little: on the paper's plant the sines need more than P0 about half the time whatever the
#: gains (gravity), so the term is mostly an offset there.
DEFAULT_WEIGHTS = {"rms_error": 1000.0, "total_variation": 0.001, "over_p0": 0.1}
DEFAULT_WORST = 0.5
#: The optimizer's keys and defaults (scipy.optimize.differential_evolution's own names).
OPTIMIZER = {"maxiter": 20, "popsize": 10, "tol": 0.01, "mutation": [0.5, 1.0],
             "recombination": 0.7}
#: Each metric of a candidate is kept as these two statistics over its draws.
STATS = ("mean", "worst")
#: Most candidates a tuning may plan (its population is held in memory), and most
#: candidate-steps (candidates × the steps of a run): a candidate's batch takes about the
#: same time per step whatever its draws (~10^4 steps/s on one core), so 10^9 is about a
#: day of one core. A budget over either cannot finish in any reasonable time: refused.
MAX_CANDIDATES = 10**6
MAX_CANDIDATE_STEPS = 10**9
#: The metric set by default: the five simulate_batch sums on the fly (the cost's three are
#: among them), the fast one.
DEFAULT_METRICS = "batch"


@dataclass(frozen=True)
class TuneSpec:
    """A checked tune spec."""

    runs: SweepSpec  #: the scenario, base, draws, seed, metrics: one point, no grid
    bounds: tuple  #: ((``pam_arm_controller:parameter``, low, high), ...) in the spec's order
    weights: tuple  #: ((metric, weight), ...)
    worst: float  #: share of the worst draw in each metric's score, in [0, 1]
    maxiter: int
    popsize: int
    tol: float
    mutation: float | tuple  #: a number, or (low, high) to dither
    recombination: float

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(key for key, _, _ in self.bounds)

    @property
    def budget(self) -> int:
        """Most candidates the optimizer evaluates: its first population and ``maxiter``
        generations of as many (scipy: popsize × the number of parameters, at least 5).
        """
        size = max(5, self.popsize * len(self.bounds))
        return size * (self.maxiter + 1)

    def gains(self, values) -> dict:
        """``pam_arm_controller:parameter`` → value, for a candidate's values in key order."""
        return {key: float(v) for key, v in zip(self.keys, values)}

    def paper(self) -> tuple[float, ...]:
        """The tuned parameters' defaults: the paper's gains (λ = 1, k = 1, STA λ = 2, W = 1,
        ρ = 0.5).
        """
        return tuple(float(schema_entry(NODES[CONTROLLER_NODE], key.partition(":")[2]).default)
                     for key in self.keys)

    def candidate(self, values) -> SweepSpec:
        """The runs of a candidate: the base with its gains, the spec's draws."""
        base = {node: dict(v) for node, v in self.runs.base.items()}
        for key, value in self.gains(values).items():
            base.setdefault(CONTROLLER_NODE, {})[key.partition(":")[2]] = value
        return dataclasses.replace(self.runs, base=base)

    def to_dict(self) -> dict:
        """The spec as YAML writes it, every default filled in."""
        runs = self.runs.to_dict()
        del runs["grid"]
        mutation = list(self.mutation) if isinstance(self.mutation, tuple) else self.mutation
        return {**runs, "tune": {key: [low, high] for key, low, high in self.bounds},
                "cost": {"weights": dict(self.weights), "worst": self.worst},
                "optimizer": {"maxiter": self.maxiter, "popsize": self.popsize, "tol": self.tol,
                              "mutation": mutation, "recombination": self.recombination}}


def score(spec: TuneSpec, row: dict, metric: str) -> float:
    """A candidate's score on ``metric``: (1 − worst)·mean + worst·(worst draw)."""
    return (1.0 - spec.worst) * row[f"{metric}_mean"] + spec.worst * row[f"{metric}_worst"]


def _mapping(key: str, raw, known: tuple[str, ...] | None) -> dict:
    require(isinstance(raw, dict), key, raw, "must be a mapping")
    for name in raw:
        if known is not None and name not in known:
            fail(f"{key}.{name}", f"unknown key: known are {', '.join(known)}")
    return raw


def _bounds(raw, runs: SweepSpec) -> tuple:
    if not isinstance(raw, dict) or not raw:
        fail("tune", "empty: give at least one pam_arm_controller:parameter with [low, high]")
    scenario_keys = (runs.profile, runs.duration, runs.settle)
    law = runs.base.get(CONTROLLER_NODE, {}).get(
        "law", schema_entry(NODES[CONTROLLER_NODE], "law").default)
    out = []
    for key, pair in raw.items():
        node, name = parameter_key(key, "tune")
        where = f"tune: {key}"
        if node != CONTROLLER_NODE:
            fail(where, f"only {CONTROLLER_NODE}'s parameters are tuned (tuned.yaml is its "
                 "parameters file); set the others in base")
        owner = name.split(".")[0]
        if owner in LAWS and owner != law:
            # The optimizer would spend its budget on a gain the runs never read.
            fail(where, f"a gain of law {owner}, but the runs use law {law} (set law in base)")
        kind = schema_entry(NODES[node], name).kind
        if kind != "double":
            fail(where, f"a {kind} parameter: only double parameters can be tuned")
        if name in runs.base.get(node, {}):
            fail(where, "also set in base: give it in one place")
        require(isinstance(pair, list) and len(pair) == 2, where, pair,
                "must be [low, high], two numbers")
        low, high = (check_value(f"{where}[{i}]", node, name, v, runs.base, scenario_keys)
                     for i, v in enumerate(pair))
        require(low < high, where, [low, high], "low must be less than high")
        # The optimizer works on (x - low) / (high - low): the width must be a number too.
        require(math.isfinite(high - low), where, [low, high], "high - low must be finite")
        out.append((str(key), low, high))
    return tuple(out)


def _cost(raw, runs: SweepSpec) -> tuple[tuple, float]:
    raw = _mapping("cost", {} if raw is None else raw, COST_KEYS)
    weights = _mapping("cost.weights", raw.get("weights", DEFAULT_WEIGHTS), None)
    known = metric_names(runs)
    out = []
    for metric, weight in weights.items():
        if metric not in known:
            fail(f"cost.weights.{metric}", f"not a metric of metrics: {runs.metrics}: known "
                 f"are {', '.join(known)}")
        value = number(f"cost.weights.{metric}", weight)
        require(value >= 0.0, f"cost.weights.{metric}", weight,
                "must be >= 0 (every metric is better lower)")
        out.append((metric, value))
    if not any(w for _, w in out):
        fail("cost.weights", "no weight > 0: nothing to minimize")
    return tuple(out), number("cost.worst", raw.get("worst", DEFAULT_WORST), 0.0, 1.0)


def _optimizer(raw) -> dict:
    raw = _mapping("optimizer", {} if raw is None else raw, tuple(OPTIMIZER))
    values = {**OPTIMIZER, **raw}
    out = {"maxiter": integer("optimizer.maxiter", values["maxiter"], 1),
           "popsize": integer("optimizer.popsize", values["popsize"], 1),
           "tol": number("optimizer.tol", values["tol"], 0.0),
           "recombination": number("optimizer.recombination", values["recombination"],
                                   0.0, 1.0)}
    mutation = values["mutation"]
    if isinstance(mutation, list):
        require(len(mutation) == 2, "optimizer.mutation", mutation,
                "must be a number or [low, high]")
        low, high = (number(f"optimizer.mutation[{i}]", m, 0.0, 2.0, high_open=True)
                     for i, m in enumerate(mutation))
        require(low <= high, "optimizer.mutation", mutation, "low must not be above high")
        out["mutation"] = (low, high)
    else:
        out["mutation"] = number("optimizer.mutation", mutation, 0.0, 2.0, high_open=True)
    return out


def _check_budget(spec: TuneSpec) -> None:
    steps = spec.runs.scenario(0).plant.steps
    if spec.budget > MAX_CANDIDATES or spec.budget * steps > MAX_CANDIDATE_STEPS:
        fail("optimizer", f"maxiter = {spec.maxiter!r}, popsize = {spec.popsize!r}: a budget "
             f"of {spec.budget:.3g} candidates ((maxiter + 1) × popsize × "
             f"{len(spec.bounds)} gains) of {steps} steps each cannot finish: a tuning plans "
             f"at most {MAX_CANDIDATES:.0e} candidates and {MAX_CANDIDATE_STEPS:.0e} "
             "candidate-steps (about a day of one core): lower maxiter or popsize")


def parse(raw) -> TuneSpec:
    """A :class:`TuneSpec` from a spec's mapping; SpecError naming the key that is wrong
    otherwise. Both corners of the bounds are checked as whole scenarios (the rules between
    parameters), and the budget against what can finish, before anything runs. Whether the
    closed loop runs at the bounds is checked by :func:`~pam_arm_analysis.sweeps.tune.tune`
    (it takes runs).
    """
    require(isinstance(raw, dict), "spec", raw, f"must be a mapping with {', '.join(TOP_KEYS)}")
    for key in raw:
        if key not in TOP_KEYS:
            fail(str(key), f"unknown key: known are {', '.join(TOP_KEYS)}")
    runs = parse_runs(raw, DEFAULT_METRICS)
    check_point(runs, 0, "base")
    bounds = _bounds(raw.get("tune"), runs)
    weights, worst = _cost(raw.get("cost"), runs)
    spec = TuneSpec(runs, bounds, weights, worst, **_optimizer(raw.get("optimizer")))
    _check_budget(spec)
    for corner, index in (("low", 1), ("high", 2)):
        check_point(spec.candidate([b[index] for b in bounds]), 0,
                    f"tune ({corner} bounds)")
    return spec


def load(path: Path) -> TuneSpec:
    """Read and check a tune spec file (YAML)."""
    return parse(read(path))
