"""A transport delay on the ΔP link, against the two laws: the study. No ROS here.

The plant applies each ΔP ``command_delay`` later (a whole number of steps, zeros at the
start: :meth:`pam_arm_sim.plant.Plant.step`), as a real link between a controller and its rig
would. Everything here is :func:`pam_arm_analysis.loop.simulate.simulate` on the paper's
scenarios with that one parameter changed, measured by :mod:`pam_arm_analysis.loop.metrics`:

* **table**: for delays of 0, 1, 2, 5 and 10 ms, CSMC and STA on the sines (eq. 32, 100 s)
  and the steps (60 s): the tracking error and the chattering of the command;
* **boundary**: where each law stops tracking, on the sines.

Definitions, and why
--------------------
* **Tracking error**: on the sines, the RMS of e over t ≥ 10 s (the reaching phase from
  q0 = 1 rad excluded, as in :func:`pam_arm_analysis.loop.metrics.compute`); on the steps,
  the RMS of e over the last 10 s of each level (0-20 s and 20-60 s), i.e. how well each
  level is held once reached, plus the overshoot after the 100° step.
* **Chattering**: the total variation of ΔP per second and the RMS of ΔP above 10 Hz
  (:mod:`pam_arm_analysis.loop.metrics`), on the controller's command.
* **Stops tracking**: on the sines, an RMS error (t ≥ 10 s) above
  :data:`~pam_arm_analysis.paper.studies.tracking.LOST` = 0.05 rad, or a state that is not
  finite. The boundary is the smallest delay
  that fails, searched on a grid of 10 ms from 10 ms up to ``limit`` and then step by step
  (1 ms) inside the first 10 ms interval that fails. No bisection: the error need not grow
  monotonically with the delay (for the CSMC it does not, past its boundary).

:func:`run` makes the :class:`Result`; its text is :mod:`.text`, its figure :mod:`.figures`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from pam_arm_analysis.formatting import Progress, quiet
from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import Run, simulate
from pam_arm_analysis.paper.studies.tracking import LOST, tracking_window
from pam_arm_analysis.paper.study import parameter
from pam_arm_common.names import CONTROLLER_NODE, PAPER_LAWS, PROFILES, run_name

__all__ = ["DELAYS_MS", "Point", "Result", "scenario", "measure", "run"]

#: Delays of the table [ms].
DELAYS_MS = (0, 1, 2, 5, 10)


def scenario(law: str, profile: str, delay_ms: int) -> Scenario:
    """The paper's ``law``/``profile`` run with ΔP applied ``delay_ms`` milliseconds late."""
    if not (isinstance(delay_ms, int) and delay_ms >= 0):
        raise ValueError(f"delay_ms = {delay_ms!r}: must be an integer >= 0")
    return Scenario.paper(law, profile, command_delay=delay_ms / 1000.0)


@dataclass(frozen=True)
class Point:
    """The figures of one run (units in the names' docs)."""

    law: str
    profile: str
    delay_ms: int
    rms_error: float  #: [rad]: sines over t ≥ 10 s; steps over the last 10 s of each level
    max_error: float  #: [rad] over the same samples
    total_variation: float  #: chattering index of ΔP [kPa/s]
    high_frequency_rms: float  #: RMS of ΔP above 10 Hz [kPa]
    overshoot_percent: float  #: steps: after the 100° step [%]; NaN on the sines
    finite: bool  #: whether the state stayed finite

    def lost(self, threshold: float = LOST) -> bool:
        """Whether the law has stopped tracking (see the module docstring)."""
        return (not self.finite) or not (self.rms_error <= threshold)


def measure(run: Run, profile: str, delay_ms: int) -> Point:
    """The :class:`Point` of a run of ``profile`` made with ``delay_ms``."""
    law = str(parameter(run, CONTROLLER_NODE, "law", "?"))
    finite = bool(np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.delta_p)))
    if not finite:
        nan = math.nan
        return Point(law, profile, delay_ms, nan, nan, nan, nan, nan, False)
    e = np.abs(np.asarray(run.e)[tracking_window(run, profile)])
    m = metrics.compute(run, settle=SETTLE)
    overshoot = math.nan
    if profile == "steps":
        later = [s for s in m.steps if s.time > 0.0 and not math.isnan(s.overshoot)]
        overshoot = later[0].overshoot_percent if later else math.nan
    return Point(law, profile, delay_ms, float(np.sqrt(np.mean(e * e))), float(e.max()),
                 m.total_variation, m.high_frequency_rms, overshoot, True)


@dataclass
class Result:
    """Everything the report's delay section states."""

    points: list  #: the table: one Point per law, profile and delay of ``delays_ms``
    scan: dict  #: law → the sines Points of the boundary search, by delay
    boundary: dict  #: law → smallest delay [ms] that stops tracking; None if none ≤ limit
    delays_ms: tuple
    threshold: float  #: LOST [rad]
    limit_ms: int  #: the search went up to this delay
    wall_time: float  #: [s]
    traces: dict = field(default_factory=dict, repr=False)  #: name → Run for the figure

    def point(self, law: str, profile: str, delay_ms: int) -> Point:
        return next(p for p in self.points
                    if (p.law, p.profile, p.delay_ms) == (law, profile, delay_ms))

    def to_dict(self) -> dict:
        """JSON-ready (NaN stays NaN: the report's writer turns it into null)."""
        return {
            "delays_ms": list(self.delays_ms), "threshold": self.threshold,
            "limit_ms": self.limit_ms, "wall_time": self.wall_time,
            "boundary_ms": dict(self.boundary),
            "points": [asdict(p) for p in self.points],
            "scan": {law: [asdict(p) for p in pts] for law, pts in self.scan.items()},
            "units": {"rms_error": "rad", "max_error": "rad", "total_variation": "kPa/s",
                      "high_frequency_rms": "kPa", "overshoot_percent": "%", "delay_ms": "ms"},
        }


def run(delays_ms: tuple = DELAYS_MS, threshold: float = LOST, limit_ms: int = 500,
        coarse_ms: int = 10, progress: Progress | None = None,
        given: dict | None = None) -> Result:
    """Run the table and the boundary search (see the module docstring).

    Parameters
    ----------
    delays_ms : tuple of int
        Delays of the table [ms].
    threshold : float
        RMS error on the sines above which a law has stopped tracking [rad].
    limit_ms : int
        Search the boundary up to this delay [ms].
    coarse_ms : int
        Step of the first search grid [ms]; the second grid has the plant's step (1 ms).
    progress : callable taking a str, optional
        Told what has been run.
    given : dict of str to Run, optional
        Undelayed runs already made, by :attr:`Scenario.name` (e.g. ``csmc_sines``): used
        for delay 0 instead of simulating them again (they are the same runs).
    """
    progress = progress or quiet
    if not (isinstance(threshold, (int, float)) and threshold > 0):
        raise ValueError(f"threshold = {threshold!r}: must be a number > 0")
    if not (isinstance(coarse_ms, int) and coarse_ms >= 1 and isinstance(limit_ms, int)
            and limit_ms >= coarse_ms):
        raise ValueError(f"coarse_ms = {coarse_ms!r}, limit_ms = {limit_ms!r}: must be "
                         "integers with 1 <= coarse_ms <= limit_ms")
    start = time.perf_counter()
    runs = _Runs(given or {}, keep={(law, "sines", max(delays_ms)) for law in PAPER_LAWS})
    table_points = []
    for profile in PROFILES:
        for law in PAPER_LAWS:
            for d in delays_ms:
                table_points.append(runs.point(law, profile, d))
        progress(f"delay study: {profile} at {', '.join(map(str, delays_ms))} ms done")
    scan: dict[str, list] = {}
    boundary: dict[str, int | None] = {}
    for law in PAPER_LAWS:
        found = boundary[law] = _boundary(runs, law, threshold, limit_ms, coarse_ms)
        scan[law] = runs.scanned(law)
        progress(f"delay study: {law} stops tracking at "
                 + (f"{found} ms" if found is not None else f"no delay up to {limit_ms} ms"))
    return Result(points=table_points, scan=scan, boundary=boundary,
                      delays_ms=tuple(delays_ms), threshold=threshold, limit_ms=limit_ms,
                      wall_time=time.perf_counter() - start, traces=runs.traces)


class _Runs:
    """The study's runs, each simulated (or taken from ``given``) and measured once."""

    def __init__(self, given: dict, keep: set):
        self.given, self.keep = given, keep  #: keep: the (law, profile, delay) to trace
        self.measured: dict[tuple, Point] = {}
        self.traces: dict[str, Run] = {}  #: name → Run, of ``keep``

    def point(self, law: str, profile: str, delay_ms: int) -> Point:
        key = (law, profile, delay_ms)
        if key not in self.measured:
            name = run_name(law, profile)
            if delay_ms == 0 and name in self.given:
                run = self.given[name]
            else:
                with np.errstate(all="ignore"):
                    run = simulate(scenario(law, profile, delay_ms))
            self.measured[key] = measure(run, profile, delay_ms)
            if key in self.keep:
                self.traces[f"{name}_{delay_ms}ms"] = run
        return self.measured[key]

    def scanned(self, law: str) -> list[Point]:
        """Every sines Point of ``law`` measured so far, by delay."""
        return sorted((p for (lw, pr, _), p in self.measured.items()
                       if lw == law and pr == "sines"), key=lambda p: p.delay_ms)


def _boundary(runs: _Runs, law: str, threshold: float, limit_ms: int,
              coarse_ms: int) -> int | None:
    """The smallest delay [ms] at which ``law`` loses the sines: every ``coarse_ms`` up to
    ``limit_ms``, then every 1 ms inside the first interval that fails (no bisection: the
    error need not grow monotonically with the delay). None if none up to ``limit_ms``.
    """
    last_ok = 0
    for d in range(coarse_ms, limit_ms + 1, coarse_ms):
        if runs.point(law, "sines", d).lost(threshold):
            return next(fine for fine in range(last_ok + 1, d + 1)
                        if runs.point(law, "sines", fine).lost(threshold))
        last_ok = d
    return None
