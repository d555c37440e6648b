"""The spec of a parameter sweep (``pam-arm sweep SPEC.yaml``), read and checked. No ROS here.

A spec names a scenario, the parameters every run takes (``base``), a grid of
``node:parameter`` keys whose cartesian product gives the points, and Monte Carlo draws per
point::

    scenario: {profile: sines, duration: 20.0}    # settle: 10.0 (optional, [s])
    base:
      pam_arm_controller: {law: sta}
    grid:
      pam_arm_controller:sta.gain: [1.0, 2.0, 3.0]
      pam_arm_sim:uncertainty: [0.0, 0.05]
    draws: 10
    spread: 0.05
    seed: 0
    metrics: all        # or batch: the five metrics simulate_batch sums on the fly

Every value goes through the nodes' own schemas (:func:`pam_arm_common.schema.from_parameters`
with ``PlantConfig``, ``ReferenceConfig`` and ``ControllerConfig``), so whatever
``pam-arm simulate --set`` takes can be swept, and a bad spec is refused, naming the key,
before anything runs.

The true plant of run (point p, draw d): with ``draws`` = 0, one run per point whose every δ_i
is scaled by 1 + ``uncertainty`` (eq. 15, as in ``pam-arm simulate``); with ``draws`` > 0,
each δ_i is scaled by 1 + ``uncertainty`` + ``spread``·U(−1, 1), the uniform number drawn by
the run's own generator, spawned from ``seed`` by its global index
(:func:`run_generator`), so that a run's draw does not depend on how the runs are chunked.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import numpy as np
import yaml

from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.loop.scenarios import NODE_CONFIGS as NODES
from pam_arm_analysis.loop.scenarios import PAPER_DURATIONS, Scenario
from pam_arm_analysis.sweeps.errors import SpecError
from pam_arm_common.names import CONTROLLER_NODE, PLANT_NODE, PROFILES, REFERENCE_NODE
from pam_arm_common.param_text import load as load_yaml
from pam_arm_common.schema import finite, from_parameters, refuse, specs, to_parameters
from pam_arm_common.schema import integer as schema_integer
from pam_arm_common.schema import require as schema_require
from pam_arm_reference.trajectories import ReferenceConfig
from pam_arm_sim.plant import PlantConfig

__all__ = ["SweepSpec", "NODES", "load", "parse", "parse_runs", "check_point",
           "check_value", "parameter_key", "fail", "integer", "number", "require", "read",
           "run_generator", "run_factors"]

TOP_KEYS = ("scenario", "base", "grid", "draws", "spread", "seed", "metrics")
#: ``metrics``: every figure of ``pam-arm simulate`` (from each run's traces), or only those
#: the batch accumulates on the fly (no traces: wider batches, faster).
METRIC_SETS = ("all", "batch")
SCENARIO_KEYS = ("profile", "duration", "settle")
#: Length of a run when the scenario gives none [s]: the paper's, as ``pam-arm simulate``.
DEFAULT_DURATION = PAPER_DURATIONS
#: Tracking metrics over t >= settle by default: as every metric of the project.
DEFAULT_SETTLE = SETTLE
#: Largest |spread|: the schema's bound on ``uncertainty`` (a δ must keep its sign).
MAX_SPREAD = next(s.high for s in specs(PlantConfig) if s.name == "uncertainty")


def fail(key: str, message: str) -> NoReturn:
    """Raise SpecError ``"key: message"`` (:func:`pam_arm_common.schema.refuse`)."""
    refuse(key, message, SpecError)


def integer(key: str, value, low: int) -> int:
    """``value`` as an int >= ``low``; SpecError ``"key = value: rule"`` otherwise."""
    return schema_integer(key, value, low=low, error=SpecError)


def number(key: str, value, low: float | None = None, high: float | None = None,
           high_open: bool = False) -> float:
    """``value`` as a finite float in [low, high] ([low, high) with ``high_open``; a bound
    None is none); SpecError ``"key = value: rule"`` otherwise.
    """
    return finite(key, value, low=low, high=high, high_open=high_open, error=SpecError)


def require(ok: bool, key: str, value, rule: str) -> None:
    """SpecError ``"key = value: rule"`` unless ``ok``."""
    schema_require(ok, key, value, rule, SpecError)


def _plain(value):
    """A config value as YAML and parquet take it (tuples → lists)."""
    return list(value) if isinstance(value, tuple) else value


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec; ``grid`` keeps the keys in the order given (the last varies
    fastest over the points, as :func:`itertools.product`).
    """

    profile: str
    duration: float
    settle: float
    base: dict  #: node → {parameter: value}, checked
    grid: tuple  #: ((``node:parameter``, (value, ...)), ...), values checked
    draws: int
    spread: float
    seed: int
    metrics: str = METRIC_SETS[0]

    @property
    def points(self) -> int:
        return math.prod(len(values) for _, values in self.grid)

    @property
    def runs_per_point(self) -> int:
        return max(self.draws, 1)

    @property
    def runs(self) -> int:
        return self.points * self.runs_per_point

    def values(self, point: int) -> dict:
        """``node:parameter`` → value at grid point ``point`` (0-based)."""
        out = {}
        for key, values in reversed(self.grid):
            point, i = divmod(point, len(values))
            out[key] = values[i]
        return dict(reversed(out.items()))

    def scenario(self, point: int) -> Scenario:
        """The three nodes' parameters at grid point ``point``."""
        params = {node: dict(values) for node, values in self.base.items()}
        for key, value in self.values(point).items():
            node, _, name = key.partition(":")
            params.setdefault(node, {})[name] = value
        return _scenario(self.profile, self.duration, params)

    def to_dict(self) -> dict:
        """The spec as YAML writes it, every default filled in: what a manifest stores."""
        return {
            "scenario": {"profile": self.profile, "duration": self.duration,
                         "settle": self.settle},
            "base": {node: {k: _plain(v) for k, v in values.items()}
                     for node, values in self.base.items()},
            "grid": {key: [_plain(v) for v in values] for key, values in self.grid},
            "draws": self.draws, "spread": self.spread, "seed": self.seed,
            "metrics": self.metrics,
        }


def _scenario(profile: str, duration: float, params: dict) -> Scenario:
    base = Scenario(plant=PlantConfig(mode="lockstep", duration=duration),
                    reference=ReferenceConfig(profile=profile))
    return base.with_parameters(params.get(PLANT_NODE), params.get(REFERENCE_NODE),
                                params.get(CONTROLLER_NODE))


def run_generator(seed: int, run: int) -> np.random.Generator:
    """The generator of global run ``run``: ``SeedSequence(seed).spawn(n)[run]`` for any
    n > run, built without spawning the others.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(run,)))


def run_factors(spec: SweepSpec, runs: np.ndarray, uncertainty: float) -> np.ndarray:
    """(8, R) δ_i scale factors of the global runs ``runs`` of one point (module docstring)."""
    centre = 1.0 + uncertainty
    if spec.draws == 0:
        return np.full((8, len(runs)), centre)
    columns = [centre + spec.spread * run_generator(spec.seed, int(g)).uniform(-1.0, 1.0, 8)
               for g in runs]
    return np.stack(columns, axis=1)


def _scenario_keys(raw) -> tuple[str, float, float]:
    require(isinstance(raw, dict), "scenario", raw,
            f"must be a mapping with {', '.join(SCENARIO_KEYS)}")
    for key in raw:
        if key not in SCENARIO_KEYS:
            fail(f"scenario.{key}", f"unknown key: known are {', '.join(SCENARIO_KEYS)}")
    profile = raw.get("profile", "sines")
    require(profile in PROFILES, "scenario.profile", profile,
            f"must be one of {', '.join(PROFILES)}")
    duration = finite("scenario.duration", raw.get("duration", DEFAULT_DURATION[profile]),
                      low=0.0, low_open=True, error=SpecError)
    settle = finite("scenario.settle", raw.get("settle", DEFAULT_SETTLE), low=0.0,
                    error=SpecError)
    return profile, duration, settle


#: Plant parameters whose nonzero values a sweep refuses (see :func:`_check_value`).
_NOISE = {("pam_arm_sim", "position_noise"), ("pam_arm_sim", "velocity_noise")}


def check_value(where: str, node: str, name: str, value, params: dict, scenario_keys) -> object:
    """``value`` of ``node:name`` in its own type, checked against its schema on top of the
    other parameters ``params``; SpecError naming ``where`` otherwise.
    """
    config_cls = NODES[node]
    trial = {n: dict(v) for n, v in params.items()}
    trial.setdefault(node, {})[name] = value
    try:
        config = from_parameters(config_cls, trial.get(node, {}))
        _scenario(*scenario_keys[:2], trial)
    except ValueError as exc:
        fail(where, str(exc))
    value = to_parameters(config)[name]
    if (node, name) in _NOISE and value:
        # The batch draws one noise array a step for all its runs, so a run's noise would
        # depend on which runs share its chunk: the table would change with the chunking.
        fail(where, "sensor noise cannot be swept yet: each run needs a noise stream of its "
             "own for the table not to depend on the chunks (run it with pam-arm simulate)")
    return value


def parameter_key(key, section: str = "grid") -> tuple[str, str]:
    """(node, name) of a ``node:parameter`` key of ``section``; SpecError otherwise."""
    node, sep, name = str(key).partition(":")
    where = f"{section}: {key}"
    if not (sep and node and name):
        fail(where, "write node:parameter, e.g. pam_arm_controller:sta.gain")
    if node not in NODES:
        fail(where, f"unknown node {node!r}: known are {', '.join(NODES)}")
    known = [s.name for s in specs(NODES[node])]
    if name not in known:
        fail(where, f"unknown parameter {name!r} of {node}: known are {', '.join(known)}")
    return node, name


def _base(raw, scenario_keys) -> dict:
    if raw is None:
        return {}
    require(isinstance(raw, dict), "base", raw, "must map node names to their parameters")
    out: dict = {}
    for node, values in raw.items():
        if node not in NODES:
            fail(f"base.{node}", f"unknown node: known are {', '.join(NODES)}")
        require(isinstance(values, dict), f"base.{node}", values,
                "must map parameter names to values")
        known = [s.name for s in specs(NODES[node])]
        for name, value in values.items():
            if name not in known:
                fail(f"base.{node}.{name}", f"unknown parameter: known are {', '.join(known)}")
            out.setdefault(node, {})[name] = check_value(
                f"base.{node}.{name}", node, name, value, out, scenario_keys)
    return out


def _grid(raw, base: dict, scenario_keys) -> tuple:
    if not isinstance(raw, dict) or not raw:
        fail("grid", "empty: give at least one node:parameter key with a list of values")
    out = []
    for key, values in raw.items():
        node, name = parameter_key(key)
        if name in base.get(node, {}):
            fail(f"grid: {key}", "also set in base: give it in one place")
        require(isinstance(values, list) and bool(values), f"grid: {key}", values,
                "must be a non-empty list of values")
        checked = tuple(check_value(f"grid: {key}[{i}]", node, name, v, base, scenario_keys)
                        for i, v in enumerate(values))
        out.append((key, checked))
    return tuple(out)


def parse_runs(raw: dict, metrics: str = METRIC_SETS[0]) -> SweepSpec:
    """The keys a sweep shares with other specs of runs (a tune spec's) — ``scenario``,
    ``base``, ``draws``, ``spread``, ``seed``, ``metrics`` (default ``metrics``) — as a spec of
    one point, no grid; SpecError naming the key that is wrong. The caller checks the keys of
    its own and that there are no others.
    """
    scenario_keys = _scenario_keys(raw.get("scenario", {}))
    base = _base(raw.get("base"), scenario_keys)
    draws = integer("draws", raw.get("draws", 0), 0)
    seed = integer("seed", raw.get("seed", 0), 0)
    spread = number("spread", raw.get("spread", 0.0), 0.0, MAX_SPREAD)
    if spread and not draws:
        fail("spread", f"{spread!r} with draws: 0 draws nothing: give draws > 0 or no spread")
    chosen = raw.get("metrics", metrics)
    require(chosen in METRIC_SETS, "metrics", chosen, f"must be one of {', '.join(METRIC_SETS)}")
    return SweepSpec(*scenario_keys, base=base, grid=(), draws=draws, spread=spread, seed=seed,
                     metrics=chosen)


def check_point(spec: SweepSpec, point: int, where: str) -> None:
    """SpecError naming ``where`` unless grid point ``point`` of ``spec`` makes runs: the
    rules between parameters hold, a duration > 0, settle within it.
    """
    try:
        duration = spec.scenario(point).plant.duration
        if duration == 0.0:
            raise ValueError("duration = 0.0: a sweep's runs need a duration > 0")
        if spec.settle >= duration:
            raise ValueError(f"scenario.settle = {spec.settle!r}: must be less than the "
                             f"duration, {duration!r} s: no sample to measure e on")
    except ValueError as exc:
        fail(where, str(exc))


def parse(raw) -> SweepSpec:
    """A :class:`SweepSpec` from a spec's mapping; :class:`SpecError` naming the key that is
    wrong otherwise, every grid point included (cross-parameter rules).
    """
    require(isinstance(raw, dict), "spec", raw, f"must be a mapping with {', '.join(TOP_KEYS)}")
    for key in raw:
        if key not in TOP_KEYS:
            fail(str(key), f"unknown key: known are {', '.join(TOP_KEYS)}")
    runs = parse_runs(raw)
    scenario_keys = (runs.profile, runs.duration, runs.settle)
    spec = dataclasses.replace(runs, grid=_grid(raw.get("grid"), runs.base, scenario_keys))
    for point in range(spec.points):
        shown = ", ".join(f"{k}={v!r}" for k, v in spec.values(point).items())
        check_point(spec, point, f"grid point {point} ({shown})")
    return spec


def read(path: Path):
    """A spec file's YAML, not yet checked; SpecError if it cannot be read."""
    try:
        return load_yaml(Path(path).read_text())  # 1e308 is a number, as users write it
    except (OSError, yaml.YAMLError) as exc:
        raise SpecError(f"spec: cannot read {path}: {exc}") from None


def load(path: Path) -> SweepSpec:
    """Read and check a spec file (YAML)."""
    return parse(read(path))

