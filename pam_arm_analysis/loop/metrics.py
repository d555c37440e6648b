"""Figures of merit of one closed-loop run, computed from its traces alone. No ROS here.

Everything here reads only the arrays of a :class:`~pam_arm_analysis.loop.simulate.Run`
(``t``, ``q``, ``q_d``, ``e``, ``s``, ``delta_p``, and ``qdot``/``tau`` for their
chattering), so a run simulated offline and a run read back from a bag are measured by the
same code. The time grid need not be uniform: each sample is taken to hold until the next
one (zero-order hold, as the plant holds ΔP), the last for the median step.

Choices, and why
----------------
* **Tracking**: RMS and max |e| over t ≥ ``settle`` (default :data:`SETTLE` = 10 s, as
  :func:`~pam_arm_analysis.loop.simulate.simulate_batch`), so the reaching phase from q0 =
  1 rad does not dominate the figure of the tracking itself.
* **Chattering index**: the total variation of ΔP per second, Σ_k |ΔP_{k+1} − ΔP_k| / T over
  the whole run (T = the run's length; the same definition as ``simulate_batch``). A relay
  that flips every few steps scores 2k/b ≈ 100 kPa per flip; a smooth command scores about
  its slew rate. It depends on dt for a chattering law (more flips per second at a finer
  step) and not for a smooth one, which is what separates the two.
* **High-frequency part**: the RMS of ΔP above ``cutoff`` = 10 Hz (t ≥ ``settle``, Welch's
  method: 1 s Hann segments, half overlapping, each detrended), and its share of the variance
  of ΔP. The references live below 0.09 Hz
  (eq. 32) and the sliding dynamics at λ/2π ≈ 0.16 Hz, two decades below the cut-off; the
  relay of the CSMC chatters at 50-500 Hz (the Nyquist frequency at 1 kHz), well above it.
  Detrending each segment keeps the large, slow gravity compensation (≈ 900 kPa, see
  docs/paper.md) from leaking above the cut-off. The RMS is the figure to read (kPa of chattering);
  the share also depends on how much the slow part of ΔP varies.
* **Steps** (reaching phases): the run's start and every jump of q_d larger than ``jump``
  between two samples (a smooth reference moves at most q̇_d·dt ≈ 5e−4 rad per 1 ms step,
  the paper's steps move 0.127 and 1.745 rad). For each: the reaching time, first |s| ≤
  ``s_threshold`` (default 0.01 rad/s, < 1 % of the 1.745 rad/s jump of s at the 100° step,
  i.e. "zero" on the scale of the paper's Figs. 18 and 24); the time from which |s| stays
  below it until the next step (the super-twisting overshoots s = 0 and twists back, so the
  two differ); the largest |s| of the opposite sign after the first crossing; the time from
  which |e| stays below ``e_tolerance``; and, where q_d is constant over the segment, the
  overshoot of q past the new level.
* **Pressure**: peak |ΔP| and the time with |ΔP| > :data:`P0` = 400 kPa (Table 2): a muscle at
  P0 ∓ ΔP would need a negative absolute pressure, which no real muscle can do.

All metrics read the controller's command ``delta_p`` (as the paper plots it), not the
plant's ``applied`` (after delay and saturation), which a bag may not carry.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pam_arm_analysis.loop.spectra import high_frequency, high_frequency_share, power_spectrum
from pam_arm_sim.model import TABLE_2

__all__ = ["Metrics", "StepResponse", "compute", "detect_steps", "step_responses", "P0", "SETTLE",
           "tracking_error", "total_variation_rate", "high_frequency_share", "high_frequency",
           "time_above", "disturbance", "power_spectrum", "settled_from"]

#: P0 of Table 2 [kPa] (P0b = P0t): |ΔP| above it means a negative absolute pressure.
P0 = TABLE_2.P0b
#: Tracking and spectra over t ≥ SETTLE [s] by default ("Tracking" above says why).
SETTLE = 10.0


def settled_from(duration: float, start: float = 0.0) -> float:
    """Where the settled window of a run of ``duration`` [s] from ``start`` [s] begins:
    :data:`SETTLE` after its start, or half-way for a run shorter than twice that.
    """
    return start + min(SETTLE, duration / 2.0)


@dataclass(frozen=True)
class StepResponse:
    """The reaching phase after one step of the reference (or after the run's start).

    NaN marks a figure that does not exist: never reached, never settled within the
    segment, or no overshoot defined because q_d is not constant over the segment.
    """

    time: float  #: start of the segment [s]
    end: float  #: end of the segment: the next step or the end of the run [s]
    size: float  #: q_d − q at the start: the move the arm must make [rad]
    s0: float  #: s at the start [rad/s]
    reaching_time: float  #: first |s| ≤ threshold, after ``time`` [s]
    surface_settling_time: float  #: from then on |s| ≤ threshold until ``end``, after ``time`` [s]
    #: largest |s| of the sign opposite to s0 after the first crossing [rad/s]
    surface_overshoot: float
    settling_time: float  #: from then on |e| ≤ e_tolerance until ``end``, after ``time`` [s]
    overshoot: float  #: largest excursion of q past the level, in the direction of the move [rad]

    @property
    def overshoot_percent(self) -> float:
        """Overshoot in % of |size|."""
        return 100.0 * self.overshoot / abs(self.size) if self.size else math.nan


@dataclass(frozen=True)
class Metrics:
    """Figures of merit of one run; units in :data:`UNITS`."""

    duration: float  #: length of the run T [s]
    settle: float  #: tracking and spectra over t ≥ settle [s]
    rms_error: float  #: RMS of e over t ≥ settle [rad]
    max_error: float  #: max |e| over t ≥ settle [rad]
    total_variation: float  #: chattering index Σ|ΔP_{k+1} − ΔP_k| / T [kPa/s]
    high_frequency_share: float  #: that part's mean square over the variance of ΔP [1]
    high_frequency_rms: float  #: RMS of the part of ΔP above ``cutoff`` (t ≥ settle) [kPa]
    cutoff: float  #: cut-off frequency of the shares [Hz]
    torque_total_variation: float  #: Σ|τ_{k+1} − τ_k| / T [N·m/s]
    velocity_high_frequency_share: float  #: share of the power of q̇ above ``cutoff`` [1]
    velocity_high_frequency_rms: float  #: RMS of q̇ above ``cutoff`` [rad/s]
    peak_delta_p: float  #: max |ΔP| [kPa]
    over_p0: float  #: time with |ΔP| > P0 [s]
    p0: float  #: the P0 of ``over_p0`` [kPa]
    s_threshold: float  #: |s| counted as reached [rad/s]
    e_tolerance: float  #: |e| counted as settled [rad]
    steps: tuple = ()  #: one :class:`StepResponse` per segment, the run's start first

    def to_dict(self) -> dict:
        """A JSON-ready dict: every value, with ``units`` beside them."""
        out = dataclasses.asdict(self)
        out["steps"] = [
            {**dataclasses.asdict(step), "overshoot_percent": step.overshoot_percent}
            for step in self.steps
        ]
        out["units"] = UNITS
        return out


#: Units of the fields of :class:`Metrics` and :class:`StepResponse`.
UNITS = {
    "duration": "s", "settle": "s", "rms_error": "rad", "max_error": "rad",
    "total_variation": "kPa/s", "high_frequency_share": "1", "high_frequency_rms": "kPa",
    "cutoff": "Hz", "torque_total_variation": "N·m/s", "velocity_high_frequency_share": "1",
    "velocity_high_frequency_rms": "rad/s",
    "peak_delta_p": "kPa", "over_p0": "s", "p0": "kPa", "s_threshold": "rad/s",
    "e_tolerance": "rad",
    "steps.time": "s", "steps.end": "s", "steps.size": "rad", "steps.s0": "rad/s",
    "steps.reaching_time": "s", "steps.surface_settling_time": "s",
    "steps.surface_overshoot": "rad/s", "steps.settling_time": "s", "steps.overshoot": "rad",
    "steps.overshoot_percent": "%",
}


def _holds(t: np.ndarray) -> np.ndarray:
    """How long each sample holds [s]: until the next one, the last for the median step."""
    if len(t) < 2:
        return np.zeros(len(t))
    gaps = np.diff(t)
    return np.append(gaps, np.median(gaps))


def _check(t: np.ndarray, *signals: np.ndarray) -> None:
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"t has shape {t.shape}: a run needs at least 2 samples on one axis")
    if not np.all(np.diff(t) > 0.0):
        raise ValueError("t: must be strictly increasing")
    for x in signals:
        if x.shape != t.shape:
            raise ValueError(f"a signal of shape {x.shape} does not match t of shape {t.shape}")


def tracking_error(t, e, settle: float = SETTLE) -> tuple[float, float]:
    """RMS and max of |e| over t ≥ ``settle``, time-weighted by each sample's hold.

    Returns
    -------
    (rms, max) : tuple of float
        In the unit of ``e`` (rad); NaN when no sample is at or after ``settle``.
    """
    t, e = np.asarray(t, float), np.asarray(e, float)
    mask = t >= settle
    if not mask.any():
        return math.nan, math.nan
    w = _holds(t)[mask]
    ae = np.abs(e[mask])
    return float(np.sqrt(np.sum(w * ae * ae) / np.sum(w))), float(ae.max())


def total_variation_rate(t, x) -> float:
    """Σ_k |x_{k+1} − x_k| divided by the run's length T = t_N−1 − t_0 + (last hold).

    For ΔP in kPa this is the chattering index [kPa/s]; for a uniform grid T = N·dt.
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    duration = t[-1] - t[0] + _holds(t)[-1]
    return float(np.sum(np.abs(np.diff(x))) / duration)


def time_above(t, x, level: float) -> float:
    """Time [s] with |x| > ``level``, each sample counted for its hold."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    return float(np.sum(_holds(t)[np.abs(x) > level]))


def detect_steps(t, q_d, jump: float = 0.01) -> np.ndarray:
    """Times [s] at which q_d jumps by more than ``jump`` [rad] from the previous sample.

    The time of a jump is that of the first sample at the new level.
    """
    t, q_d = np.asarray(t, float), np.asarray(q_d, float)
    return t[1:][np.abs(np.diff(q_d)) > jump]


def _first(mask: np.ndarray) -> int:
    """Index of the first True, −1 if none."""
    i = int(np.argmax(mask))
    return i if mask[i] else -1


def _stays_from(t: np.ndarray, outside: np.ndarray, start: int) -> float:
    """The time after t[start] from which ``outside`` stays False; NaN when it is True at
    the segment's last sample (not settled yet).
    """
    if not outside.any():
        return 0.0
    last = len(outside) - 1 - int(np.argmax(outside[::-1]))
    if last == len(outside) - 1:
        return math.nan
    return float(t[start + last + 1] - t[start])


def step_responses(t, q, q_d, e, s, step_times=None, s_threshold: float = 0.01,
                   e_tolerance: float = 0.01, jump: float = 0.01) -> tuple:
    """One :class:`StepResponse` per segment: the run's start, then each step.

    Parameters
    ----------
    t : array [s]; q, q_d, e : arrays [rad]; s : array [rad/s]
        The run's traces, e = q − q_d (eq. 16), s = ė + λe (eq. 19).
    step_times : sequence of float, optional
        The steps' times [s]; by default detected from q_d with :func:`detect_steps`.
        A step at the run's first sample merges with the start.
    s_threshold : float
        |s| counted as zero [rad/s].
    e_tolerance : float
        |e| counted as settled [rad].
    jump : float
        Smallest jump of q_d taken for a step [rad], when detecting.
    """
    t, q, q_d, e, s = (np.asarray(x, float) for x in (t, q, q_d, e, s))
    _check(t, q, q_d, e, s)
    if step_times is None:
        step_times = detect_steps(t, q_d, jump)
    starts = sorted({0} | {int(np.searchsorted(t, ts)) for ts in step_times
                           if t[0] <= ts <= t[-1]})
    bounds = starts + [len(t)]
    out = []
    for i0, i1 in zip(bounds, bounds[1:]):
        ts, qs, qds, es, ss = t[i0:i1], q[i0:i1], q_d[i0:i1], e[i0:i1], s[i0:i1]
        end = float(t[i1]) if i1 < len(t) else float(t[-1] + _holds(t)[-1])
        size = float(qds[0] - qs[0])
        reached = _first(np.abs(ss) <= s_threshold)
        reaching = float(ts[reached] - ts[0]) if reached >= 0 else math.nan
        surface_settling = _stays_from(t, np.abs(ss) > s_threshold, i0)
        s_sign = np.sign(ss[0])
        crossed = _first(np.sign(ss) == -s_sign) if s_sign else -1
        surface_overshoot = float(np.max(-s_sign * ss[crossed:])) if crossed >= 0 else 0.0
        settling = _stays_from(t, np.abs(es) > e_tolerance, i0)
        constant = np.ptp(qds) <= 1e-12 * max(1.0, abs(qds[0]))
        if constant and size:
            overshoot = max(0.0, float(np.max((qs - qds[0]) * np.sign(size))))
        else:
            overshoot = math.nan
        out.append(StepResponse(
            time=float(ts[0]), end=end, size=size, s0=float(ss[0]), reaching_time=reaching,
            surface_settling_time=surface_settling, surface_overshoot=surface_overshoot,
            settling_time=settling, overshoot=overshoot,
        ))
    return tuple(out)


def compute(run, settle: float = SETTLE, cutoff: float = 10.0, p0: float = P0,
            s_threshold: float = 0.01, e_tolerance: float = 0.01, step_times=None,
            jump: float = 0.01) -> Metrics:
    """The :class:`Metrics` of a run, from its arrays only.

    Parameters
    ----------
    run : Run
        Needs the arrays ``t`` [s], ``q``, ``q_d``, ``e`` [rad], ``qdot``, ``s`` [rad/s],
        ``tau`` [N·m] and ``delta_p`` [kPa], one value per control step.
    settle : float
        Tracking errors and spectra over t ≥ settle [s].
    cutoff : float
        Cut-off of the high-frequency shares [Hz].
    p0 : float
        Pressure beyond which a muscle would need a negative absolute pressure [kPa].
    s_threshold, e_tolerance, step_times, jump
        See :func:`step_responses`.
    """
    _positive("cutoff", cutoff)
    _positive("s_threshold", s_threshold)
    _positive("e_tolerance", e_tolerance)
    _positive("jump", jump)
    if not (isinstance(settle, (int, float)) and math.isfinite(settle)):
        raise ValueError(f"settle = {settle!r}: must be a finite number")
    if not (isinstance(p0, (int, float)) and math.isfinite(p0) and p0 >= 0.0):
        raise ValueError(f"p0 = {p0!r}: must be finite and >= 0")
    t = np.asarray(run.t, float)
    arrays = {name: np.asarray(getattr(run, name), float)
              for name in ("q", "q_d", "e", "qdot", "s", "tau", "delta_p")}
    _check(t, *arrays.values())
    dp = arrays["delta_p"]
    rms, worst = tracking_error(t, arrays["e"], settle)
    share, hf_rms = high_frequency(t, dp, cutoff, settle)
    v_share, v_rms = high_frequency(t, arrays["qdot"], cutoff, settle)
    return Metrics(
        duration=float(t[-1] - t[0] + _holds(t)[-1]),
        settle=float(settle),
        rms_error=rms,
        max_error=worst,
        total_variation=total_variation_rate(t, dp),
        high_frequency_share=share,
        high_frequency_rms=hf_rms,
        cutoff=float(cutoff),
        torque_total_variation=total_variation_rate(t, arrays["tau"]),
        velocity_high_frequency_share=v_share,
        velocity_high_frequency_rms=v_rms,
        peak_delta_p=float(np.max(np.abs(dp))),
        over_p0=time_above(t, dp, p0),
        p0=float(p0),
        s_threshold=float(s_threshold),
        e_tolerance=float(e_tolerance),
        steps=step_responses(t, arrays["q"], arrays["q_d"], arrays["e"], arrays["s"],
                             step_times, s_threshold, e_tolerance, jump),
    )


def _positive(name: str, value) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value!r}: must be finite and > 0")


def disturbance(q, qdot, qddot, nominal, true) -> tuple[np.ndarray, np.ndarray]:
    """The matched uncertainty Δf = f − f0 of eq. 15 along a trajectory, and its derivative.

    Parameters
    ----------
    q [rad], qdot [rad/s], qddot [rad/s²] : arrays
        The trajectory; q̈ is needed for dΔf/dt (e.g. f(q, q̇) + b·ΔP of the true model).
    nominal, true : Model
        The controller's f0 and the plant's f (:class:`~pam_arm_sim.model.Model`).

    Returns
    -------
    (Δf [rad/s²], dΔf/dt [rad/s³]) : arrays
        dΔf/dt = ∂Δf/∂q·q̇ + ∂Δf/∂q̇·q̈ within the column in force, so it is φ of eq. 31
        without the jump of Δf where q̇ changes sign (δ2, δ5, δ8 change sign there, eq. 7):
        the bound Φ of eq. 30 is compared with this, the jumps are reported apart.
    """
    q, qdot, qddot = (np.asarray(x, float) for x in (q, qdot, qddot))
    pos = np.asarray(true.positive) - np.asarray(nominal.positive)
    neg = np.asarray(true.negative) - np.asarray(nominal.negative)
    d = np.where(qdot > 0.0, pos[:, None], neg[:, None])
    d1, d2, d3, d4, d5, d6, d7, d8 = d
    df = ((d1 * q + d2) * q + d3) * q + ((d4 * qdot + d5) * qdot + d6) * qdot \
        + d7 * np.cos(q) + d8
    d_dq = (3.0 * d1 * q + 2.0 * d2) * q + d3 - d7 * np.sin(q)
    d_dqdot = (3.0 * d4 * qdot + 2.0 * d5) * qdot + d6
    return df, d_dq * qdot + d_dqdot * qddot
