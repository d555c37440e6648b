"""Robustness maps of the report: three sweeps, each a heatmap of the tracking error over two
parameters, the median and the worst draw of every cell. The study; no ROS here.

* **STA gains**: λ (``sta.gain``) × W (``sta.integral_gain``), with eq. 30 as printed drawn
  on the map (the curve λ = λ_min(W) and the line W = Φ/Γm, from
  :func:`pam_arm_control.conditions.sta_conditions`);
* **uncertainty × delay**: the plant's ``uncertainty`` × ``command_delay``, CSMC and STA;
* **pressure lag × encoder**: ``pressure_time_constant`` × ``position_resolution``, both laws.

Each map is a :class:`~pam_arm_analysis.sweeps.sweep_spec.SweepSpec` built here in code and run by
:func:`~pam_arm_analysis.sweeps.sweep.sweep` on local processes with a fixed seed; its cells are
:func:`~pam_arm_analysis.sweeps.sweep_map.compute_map` of the table, one map per law. A cell
*tracks* when its worst draw's RMS e stays within
:data:`~pam_arm_analysis.paper.studies.tracking.LOST`. :func:`run` makes the :class:`Result`;
the text of the section is made from its cells (:mod:`.text`), the figures by :mod:`.figures`.
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pam_arm_analysis.formatting import Progress, quiet, ticker
from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.paper.studies.tracking import LOST
from pam_arm_analysis.sweeps.sweep import sweep
from pam_arm_analysis.sweeps.sweep_map import Map, compute_map
from pam_arm_analysis.sweeps.sweep_spec import SweepSpec, parse
from pam_arm_common.names import CONTROLLER_NODE, PAPER_LAWS, PLANT_NODE
from pam_arm_control.conditions import sta_conditions
from pam_arm_control.law import SuperTwisting

__all__ = ["Definition", "MAPS", "Result", "run", "sweep_spec", "eq30_lambda_min",
           "eq30_holds", "W_MIN", "EQ30_BOUNDS"]

#: The metric of every map: RMS of the true e over t ≥ :data:`SETTLE` [rad].
METRIC = "rms_error"
#: Length of each run [s]: the paper's sines (eq. 32, 100 s) cut to fit the demo's time.
DURATION = 20.0
#: Monte Carlo draws per grid point, and their spread around 1 + uncertainty (±5 % of Table 3,
#: as the report's Monte Carlo study).
DRAWS = 10
SPREAD = 0.05
SEED = 0
#: The grid key of the law, for the maps of both laws.
LAW = f"{CONTROLLER_NODE}:law"
#: Φ, Γm, ΓM of eq. 30: the paper's, as :func:`~pam_arm_control.conditions.sta_conditions` takes
#: them.
EQ30_BOUNDS = {name: p.default for name, p in inspect.signature(sta_conditions).parameters.items()
               if name in ("phi", "gamma_min", "gamma_max")}
#: W = Φ/Γm of eq. 30 with those bounds: W must exceed it.
W_MIN = sta_conditions(SuperTwisting(1.0, 1.0, 0.5), warn=False).W_min


def _plain(v: float) -> str:
    return f"{v:g}"


def _milli(v: float) -> str:
    return f"{v * 1e3:g}"


def _percent(v: float) -> str:
    return f"{v * 100:+g}" if v else "0"


def _bits(v: float) -> str:
    """An encoder step as the bits of an encoder with that step per turn; 0 = exact."""
    return f"{math.log2(2 * math.pi / v):.3g}" if v else "exact"


@dataclass(frozen=True)
class Axis:
    """One axis of a map: a grid key, its values and how the report names them."""

    key: str  #: ``node:parameter``
    values: tuple
    name: str  #: in words, e.g. "command delay"
    unit: str  #: of the ticks, e.g. "ms"
    tick: Callable[[float], str] = _plain  #: a value as its tick (in ``unit``)

    @property
    def label(self) -> str:
        return f"{self.name} [{self.unit}]" if self.unit else self.name

    def ticks(self) -> list[str]:
        return [self.tick(v) for v in self.values]

    def value(self, value) -> str:
        """A value with its unit: "25 ms", "exact"."""
        tick = self.tick(value)
        return f"{tick} {self.unit}" if self.unit and tick[-1].isdigit() else tick

    def say(self, value) -> str:
        """A value in words: "command delay = 25 ms", "encoder resolution = exact"."""
        return f"{self.name} = {self.value(value)}"


@dataclass(frozen=True)
class Definition:
    """One robustness map: its axes (x varies along a row), the laws, what every run takes."""

    name: str  #: key in metrics.json, stem of the figure
    title: str
    x: Axis
    y: Axis
    laws: tuple = PAPER_LAWS
    plant: dict = field(default_factory=dict)  #: plant parameters beyond the grid's
    eq30: bool = False  #: draw and state eq. 30 (x = W, y = λ)

    @property
    def picture(self) -> str:
        """The file name of its figure."""
        return f"robustness_{self.name}.png"


MAPS = (
    Definition(
        "sta_gains", "STA gains λ × W",
        Axis(f"{CONTROLLER_NODE}:sta.integral_gain", (0.1, 0.2, 0.5, 1.0, 2.0, 5.0), "W", ""),
        Axis(f"{CONTROLLER_NODE}:sta.gain", (0.1, 0.2, 0.5, 1.0, 2.0, 5.0), "λ", ""),
        laws=("sta",), plant={"uncertainty": 0.0}, eq30=True),
    Definition(
        "uncertainty_delay", "Uncertainty × transport delay of ΔP",
        Axis(f"{PLANT_NODE}:command_delay", (0.0, 0.005, 0.01, 0.025, 0.05, 0.1),
             "command delay", "ms", _milli),
        Axis(f"{PLANT_NODE}:uncertainty", (-0.2, -0.1, 0.0, 0.05, 0.1, 0.2), "uncertainty",
             "%", _percent)),
    Definition(
        "lag_encoder", "Pressure lag × encoder resolution",
        Axis(f"{PLANT_NODE}:pressure_time_constant", (0.0, 0.01, 0.02, 0.05, 0.1, 0.2),
             "pressure lag τ", "ms", _milli),
        Axis(f"{PLANT_NODE}:position_resolution",
             (0.0, *(2 * math.pi / 2**bits for bits in (16, 12, 10, 8, 6))),
             "encoder resolution", "bits", _bits),
        plant={"uncertainty": 0.0}),
)


def sweep_spec(d: Definition, duration: float = DURATION, settle: float = SETTLE,
               draws: int = DRAWS, seed: int = SEED) -> SweepSpec:
    """The sweep of map ``d``: the sines, the law slowest (if both), then y, then x."""
    grid = {LAW: list(d.laws)} if len(d.laws) > 1 else {}
    grid.update({d.y.key: list(d.y.values), d.x.key: list(d.x.values)})
    base = {PLANT_NODE: dict(d.plant)}
    if len(d.laws) == 1:
        base[CONTROLLER_NODE] = {"law": d.laws[0]}
    return parse({"scenario": {"profile": "sines", "duration": duration, "settle": settle},
                  "base": base, "grid": grid, "draws": draws, "spread": SPREAD, "seed": seed,
                  "metrics": "batch"})


def eq30_lambda_min(w) -> np.ndarray:
    """λ_min(W) of eq. 30 as printed, for each W (inf where W ≤ Φ)."""
    return np.array([sta_conditions(SuperTwisting(1.0, float(x), 0.5), warn=False).lambda_min
                     for x in np.atleast_1d(w)])


def eq30_holds(gain: float, integral_gain: float) -> bool:
    """Whether eq. 30 (W > Φ/Γm and λ² ≥ λ_min²) holds for these STA gains."""
    c = sta_conditions(SuperTwisting(gain, integral_gain, 0.5), warn=False)
    return c.W_ok and c.lambda_ok


@dataclass
class Result:
    """Everything the report's section on the maps states."""

    definitions: tuple
    maps: dict  #: definition name → law → :class:`~pam_arm_analysis.sweeps.sweep_map.Map`
    duration: float
    settle: float
    draws: int
    seed: int
    workers: int
    wall_time: dict  #: definition name → [s]
    threshold: float = LOST  #: worst-draw RMS e [rad] up to which a cell tracks
    spread: float = SPREAD

    def definition(self, name: str) -> Definition:
        return next(d for d in self.definitions if d.name == name)

    def tracks(self, m: Map) -> np.ndarray:
        """Which cells track: worst draw finite and within :attr:`threshold`."""
        return np.isfinite(m.worst) & (m.worst <= self.threshold)

    def to_dict(self) -> dict:
        """JSON-ready: every cell's median and worst, the axes, the settings."""
        out = {"metric": METRIC, "unit": "rad", "profile": "sines", "duration": self.duration,
               "settle": self.settle, "draws": self.draws, "spread": self.spread,
               "seed": self.seed, "workers": self.workers, "threshold": self.threshold,
               "wall_time": sum(self.wall_time.values()), "maps": {}}
        for d in self.definitions:
            entry = {"title": d.title, "x": d.x.key, "y": d.y.key, "xs": list(d.x.values),
                     "ys": list(d.y.values), "plant": d.plant, "wall_time": self.wall_time[d.name],
                     "laws": {law: {"median": m.median, "worst": m.worst, "runs": m.runs,
                                    "tracks": self.tracks(m)}
                              for law, m in self.maps[d.name].items()}}
            if d.eq30:
                entry["eq30"] = {"W_min": W_MIN, "lambda_min": eq30_lambda_min(d.x.values)}
            out["maps"][d.name] = entry
        return out


def _table(path: Path) -> dict:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pydict()


def _rows(table: dict, law: str) -> dict:
    """The rows of ``table`` of one law (all of them when the law is not a grid key)."""
    if LAW not in table:
        return table
    keep = [i for i, value in enumerate(table[LAW]) if value == law]
    return {name: [column[i] for i in keep] for name, column in table.items()}


def run(definitions: tuple = MAPS, duration: float = DURATION, settle: float = SETTLE,
        draws: int = DRAWS, seed: int = SEED, workers: int | None = None,
        progress: Progress | None = None) -> Result:
    """Run the sweep of each map and compute its cells.

    Parameters
    ----------
    definitions : tuple of Definition
        The maps (by default :data:`MAPS`).
    duration, settle : float
        Length of each run and start of the tracking measure [s].
    draws, seed : int
        Monte Carlo draws per grid point, and the seed they are spawned from.
    workers : int, optional
        Local processes (default: the CPU count); 1 runs in this process.
    progress : callable taking a str, optional
        Told how far each sweep is, every few seconds.
    """
    if importlib.util.find_spec("pyarrow") is None:
        raise ImportError("the robustness maps read their sweeps' tables with pyarrow: install "
                          "pam-arm[sweep], or leave the maps out of the report's sections")
    progress = progress or quiet
    workers = workers or os.cpu_count() or 1
    maps, wall = {}, {}
    for d in definitions:
        spec = sweep_spec(d, duration, settle, draws, seed)
        what = (f"robustness map {d.name}: {spec.points} points × {spec.runs_per_point} "
                f"draws × {duration:g} s")
        start = time.perf_counter()
        tick = ticker(progress, what, every=5.0)
        with tempfile.TemporaryDirectory(prefix="pam-arm-maps-") as folder:
            table = _table(sweep(spec, Path(folder) / d.name, workers=workers,
                                 chunk_size=spec.runs_per_point, progress=tick))
        maps[d.name] = {law: compute_map(spec, _rows(table, law), d.x.key, d.y.key, METRIC)
                        for law in d.laws}
        wall[d.name] = time.perf_counter() - start
        progress(f"{what}: done in {wall[d.name]:.1f} s")
    return Result(tuple(definitions), maps, duration, settle, draws, seed, workers, wall)
