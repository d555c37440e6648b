"""What ``pam-arm report`` measures on one run: the figures of merit an engineer compares,
each with its unit, or the reason it cannot be had. No ROS here.

The numbers are :func:`pam_arm_analysis.loop.metrics.compute`'s (the same code that measures
offline runs, sweeps and the paper's report), on the error scored against the truth where the
run has it (``plant_state``) and against the measured q otherwise.

Choices, and why
----------------
* **The settled window fits the run**: tracking and spectra over t ≥ t_0 + min(10 s, T/2),
  for a run of length T starting at t_0. The paper's runs (T = 60 or 100 s from t = 0) keep
  their 10 s; a 5 s run is measured over its second half instead of being refused.
* **Per step of the reference** (and the run's start): the rise time from 10 % to 90 % of the
  move, the overshoot past the new level in % of the move, the settling time into
  |e| ≤ 0.01 rad, and the steady-state error, the mean e over the last 10 % of the segment.
  The first two need a constant q_d over the segment (a step), not a moving one (sines).
* **Time saturated**: the time ``plant_state`` flags the valves' clip as active; without
  ``plant_state``, the time |ΔP| exceeds the stored ``delta_p_limit``; with neither, unknown.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.simulate import Run
from pam_arm_common.names import PLANT_NODE

__all__ = ["Value", "StepMeasures", "RunMeasures", "measure", "METRICS", "STEP_METRICS",
           "settle_time"]


#: Each run metric: key → (label, unit). Lower is better for every one.
METRICS = {
    "rms_error": ("RMS e (settled)", "rad"),
    "max_error": ("max |e| (settled)", "rad"),
    "total_variation": ("ΔP total variation", "kPa/s"),
    "high_frequency_share": ("ΔP power above 10 Hz", "1"),
    "high_frequency_rms": ("ΔP RMS above 10 Hz", "kPa"),
    "time_saturated": ("time saturated", "s"),
    "over_p0": ("time |ΔP| > P0", "s"),
    "peak_delta_p": ("peak |ΔP|", "kPa"),
}
#: Each metric of a step: key → (label, unit).
STEP_METRICS = {
    "rise_time": ("rise time 10-90 %", "s"),
    "overshoot": ("overshoot", "%"),
    "settling_time": ("settling time", "s"),
    "steady_state_error": ("steady-state e", "rad"),
}


@dataclass(frozen=True)
class Value:
    """One figure: its value, or None and the reason it cannot be had."""

    value: float | None
    unit: str
    why: str | None = None

    @classmethod
    def of(cls, value: float, unit: str, why_nan: str) -> Value:
        """``value``, or None with ``why_nan`` when it is NaN."""
        value = float(value)
        return cls(None, unit, why_nan) if math.isnan(value) else cls(value, unit)

    def to_dict(self) -> dict:
        """``{"value": x, "unit": u}``, with ``"why"`` where there is no value."""
        out = {"value": self.value, "unit": self.unit}
        return out if self.why is None else {**out, "why": self.why}


@dataclass(frozen=True)
class StepMeasures:
    """The response to one step of the reference (or to the run's start)."""

    time: float  #: start of the segment [s]
    end: float  #: its end: the next step, or the run's end [s]
    size: float  #: the move q_d − q at its start [rad]
    values: dict  #: key of :data:`STEP_METRICS` → :class:`Value`

    def to_dict(self) -> dict:
        return {"time": self.time, "end": self.end, "size": self.size,
                **{k: v.to_dict() for k, v in self.values.items()}}


@dataclass(frozen=True)
class RunMeasures:
    """Everything the report says of one run."""

    name: str  #: the run's name in tables and legends (its bag's folder name)
    source: str  #: the bag it was read from
    scored_on: str  #: ``truth`` (plant_state's q) or ``measured`` (joint_states' q)
    start: float  #: the first controlled step [s]
    duration: float  #: T [s]
    settle: float  #: the settled window starts here [s]
    values: dict  #: key of :data:`METRICS` → :class:`Value`
    steps: tuple  #: :class:`StepMeasures`, the run's start first
    notes: tuple = ()  #: what a reader must know (a run recorded from its middle, ...)

    def to_dict(self) -> dict:
        """A JSON-ready dict of every number, with units and reasons."""
        out = dataclasses.asdict(self)
        out["values"] = {k: v.to_dict() for k, v in self.values.items()}
        out["steps"] = [s.to_dict() for s in self.steps]
        out["notes"] = list(self.notes)
        return out


def settle_time(t: np.ndarray) -> float:
    """Where the settled window of a run sampled at ``t`` [s] starts (module docstring)."""
    duration = float(t[-1] - t[0]) + (float(t[1] - t[0]) if len(t) > 1 else 0.0)
    return metrics.settled_from(duration, float(t[0]))


def scored(run: Run) -> Run:
    """The run with e = q − q_d on its q: the truth where it has it."""
    return dataclasses.replace(run, e=np.asarray(run.q, float) - np.asarray(run.q_d, float))


def measure(name: str, run: Run, source: str = "") -> RunMeasures:
    """The :class:`RunMeasures` of ``run`` (see the module docstring for each choice).

    Parameters
    ----------
    name : str
        The run's name in the report (its row and figure labels).
    run : Run
        The run, from a bag (:func:`~pam_arm_analysis.loop.runs.read_run`) or offline.
    source : str
        Where the run came from (e.g. the bag's path), said with it; "" = nothing to say.
    """
    if len(run.t) < 2:
        raise ValueError(f"{name}: {len(run.t)} controlled step(s): too short to measure")
    run = scored(run)
    settle = settle_time(run.t)
    m = metrics.compute(run, settle=settle)
    window = f"the settled window from t = {settle:g} s"
    values = {
        "rms_error": Value.of(m.rms_error, "rad", f"no sample in {window}"),
        "max_error": Value.of(m.max_error, "rad", f"no sample in {window}"),
        "total_variation": Value.of(m.total_variation, "kPa/s", "no ΔP"),
        "high_frequency_share": Value.of(m.high_frequency_share, "1",
                                         f"fewer than 8 samples in {window}"),
        "high_frequency_rms": Value.of(m.high_frequency_rms, "kPa",
                                       f"fewer than 8 samples in {window}"),
        "time_saturated": _time_saturated(run),
        "over_p0": Value(m.over_p0, "s"),
        "peak_delta_p": Value(m.peak_delta_p, "kPa"),
    }
    notes = []
    if run.t[0] > 0.5 * (run.t[1] - run.t[0]) + 1e-9:
        notes.append(f"recorded from the middle of a run: analysed from t = {run.t[0]:g} s")
    notes += [f"lost t = {start:g}-{end:g} s with a damaged chunk (recovered around by "
              f"pam-arm bag reindex)" for start, end in run.lost]
    if not run.truth:
        notes.append("no plant_state in the bag: errors are scored on the measured q")
    return RunMeasures(name=name, source=source, scored_on="truth" if run.truth else "measured",
                       start=float(run.t[0]), duration=m.duration, settle=settle,
                       values=values, steps=tuple(_steps(run, m)), notes=tuple(notes))


def _time_saturated(run: Run) -> Value:
    if run.saturated is not None:
        return Value(metrics.time_above(run.t, run.saturated, 0.5), "s")
    limit = run.parameters.get(PLANT_NODE, {}).get("delta_p_limit")
    if limit is None:
        return Value(None, "s", "neither plant_state nor the plant's delta_p_limit in the bag")
    if limit <= 0.0:
        return Value(0.0, "s")  # no limit: the valves never clip
    return Value(metrics.time_above(run.t, run.delta_p, limit), "s")


def _steps(run: Run, m: metrics.Metrics):
    t, q, q_d, e = (np.asarray(x, float) for x in (run.t, run.q, run.q_d, run.e))
    for response in m.steps:
        i0, i1 = np.searchsorted(t, response.time), np.searchsorted(t, response.end)
        i1 = max(i1, i0 + 1)
        qs, qds, es = q[i0:i1], q_d[i0:i1], e[i0:i1]
        moving = np.ptp(qds) > 1e-12 * max(1.0, abs(qds[0]))
        tail = es[int(len(es) * 0.9):]
        values = {
            "rise_time": _rise_time(t[i0:i1], qs, qds, moving),
            "overshoot": (Value(None, "%", "q_d moves over the segment: no level to pass")
                          if moving else Value.of(response.overshoot_percent, "%",
                                                  "no move at this step")),
            "settling_time": Value.of(response.settling_time, "s",
                                      f"|e| is above {m.e_tolerance:g} rad at the segment's end"),
            "steady_state_error": Value(float(np.mean(tail)), "rad"),
        }
        yield StepMeasures(time=response.time, end=response.end, size=response.size,
                           values=values)


def _rise_time(t: np.ndarray, q: np.ndarray, q_d: np.ndarray, moving: bool) -> Value:
    """From 10 % to 90 % of the move from q(t_0) to the level q_d."""
    if moving:
        return Value(None, "s", "q_d moves over the segment: no level to rise to")
    move = q_d[0] - q[0]
    if move == 0.0:
        return Value(None, "s", "no move at this step")
    progress = (q - q[0]) / move
    low, high = np.flatnonzero(progress >= 0.1), np.flatnonzero(progress >= 0.9)
    if not len(high):
        return Value(None, "s", "q never reached 90 % of the move")
    return Value(float(t[high[0]] - t[low[0]]), "s")
