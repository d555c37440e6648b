"""Figures of merit of a run (pam_arm_analysis.loop.metrics), on signals whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import Run, simulate
from pam_arm_sim.model import TABLE_3

DT = 0.001


def grid(duration: float, dt: float = DT) -> np.ndarray:
    return np.arange(round(duration / dt)) * dt


def synthetic_run(t, q, q_d, s, delta_p, qdot=None, tau=None) -> Run:
    """A Run from given traces (the rest zeros), as a bag reader would build one."""
    zeros = np.zeros_like(t)
    return Run(t=t, q=q, qdot=zeros if qdot is None else qdot, tau=zeros if tau is None else tau,
               q_d=q_d, qdot_d=zeros, qddot_d=zeros, e=q - q_d, e_dot=zeros, s=s,
               u_eq=zeros, u_sw=zeros, delta_p=delta_p, applied=delta_p)


def test_tracking_error_after_settling():
    t = grid(20.0)
    e = np.where(t < 10.0, 5.0, 0.003 * np.sin(2 * np.pi * t))
    rms, worst = metrics.tracking_error(t, e, settle=10.0)
    assert rms == pytest.approx(0.003 / math.sqrt(2), rel=1e-6)
    assert worst == pytest.approx(0.003, rel=1e-6)
    assert all(math.isnan(x) for x in metrics.tracking_error(t, e, settle=30.0))


def test_tracking_error_weights_samples_by_their_hold_on_an_uneven_grid():
    t = np.array([0.0, 1.0, 1.5, 2.0])  # holds 1, 0.5, 0.5 and the median 0.5
    e = np.array([1.0, 2.0, 2.0, 2.0])
    rms, _ = metrics.tracking_error(t, e, settle=0.0)
    assert rms == pytest.approx(math.sqrt((1 * 1 + 4 * 1.5) / 2.5), rel=1e-14)


def test_total_variation_of_a_relay():
    # ±A flipping every step: each flip is 2A, one per step of dt, so TV/s = 2A/dt.
    t = grid(1.0)
    relay = 50.0 * (-1.0) ** np.arange(len(t))
    assert metrics.total_variation_rate(t, relay) == pytest.approx(2 * 50.0 * (len(t) - 1) / 1.0)
    # A slow ramp scores its slope.
    assert metrics.total_variation_rate(t, 30.0 * t) == pytest.approx(30.0 * (1 - DT), rel=1e-9)


def test_high_frequency_part_of_two_sines():
    t = grid(20.0)
    slow, fast = 300.0 * np.sin(2 * np.pi * 0.1 * t), 20.0 * np.sin(2 * np.pi * 120.0 * t)
    share, rms = metrics.high_frequency(t, 900.0 + slow + fast, cutoff=10.0)
    assert rms == pytest.approx(20.0 / math.sqrt(2), rel=1e-3)
    assert share == pytest.approx(20.0**2 / (20.0**2 + 300.0**2), rel=1e-3)
    # The RMS does not depend on the slow part: a trend and another slow sine change nothing.
    other = metrics.high_frequency(t, 40.0 * t - 500.0 * np.cos(2 * np.pi * 0.03 * t) + fast)
    assert other[1] == pytest.approx(rms, rel=1e-3)
    assert metrics.high_frequency_share(t, 900.0 + slow, cutoff=10.0) < 1e-6
    assert metrics.high_frequency(t, np.full_like(t, 3.0)) == (0.0, 0.0)


def test_high_frequency_share_only_after_settling():
    t = grid(20.0)
    x = np.where(t < 5.0, 50.0 * (-1.0) ** np.arange(len(t)), np.sin(2 * np.pi * 0.1 * t))
    assert metrics.high_frequency_share(t, x, settle=0.0) > 0.5
    assert metrics.high_frequency_share(t, x, settle=5.0) < 1e-6


def test_time_above():
    t = grid(10.0)
    x = 1000.0 * np.sin(2 * np.pi * 0.1 * t)  # |x| > 500 for 2/3 of each period
    assert metrics.time_above(t, x, 500.0) == pytest.approx(10.0 * 2 / 3, abs=2 * DT)


def test_detect_steps_from_the_reference():
    t = grid(60.0)
    q_d = np.where(t < 20.0, 0.872665, 2.617994)
    np.testing.assert_allclose(metrics.detect_steps(t, q_d), [20.0])
    sines = np.pi / 2 + 0.5 * sum(np.sin(2 * np.pi * f * t) for f in (0.02, 0.05, 0.09))
    assert len(metrics.detect_steps(t, sines)) == 0


def test_reaching_settling_and_overshoot_of_a_known_response():
    # s decays as s0·e^(−t/τ) after each step: the first |s| ≤ threshold is at τ·ln(|s0|/thr).
    t = grid(30.0)
    tau, thr = 0.5, 0.01
    q_d = np.where(t < 10.0, 0.0, 1.0)
    since = np.where(t < 10.0, t, t - 10.0)
    s0 = np.where(t < 10.0, 0.2, -1.0)
    s = s0 * np.exp(-since / tau)
    # q approaches each level with an overshoot of about 5 % at 2 s after the step.
    bump = np.exp(-((since - 2.0) / 0.3) ** 2)
    q = np.where(t < 10.0, 0.1 * np.exp(-t), 1.0 - np.exp(-3.0 * since) + 0.05 * bump)
    m = metrics.compute(synthetic_run(t, q, q_d, s, np.zeros_like(t)), s_threshold=thr,
                        e_tolerance=1e-3)
    start, jump = m.steps
    assert (start.time, start.end, jump.time, jump.end) == (0.0, 10.0, 10.0, pytest.approx(30.0))
    assert start.reaching_time == pytest.approx(tau * math.log(0.2 / thr), abs=DT)
    assert jump.reaching_time == pytest.approx(tau * math.log(1.0 / thr), abs=DT)
    assert jump.surface_settling_time == jump.reaching_time  # monotone: no twisting
    assert jump.surface_overshoot == 0.0
    assert jump.size == pytest.approx(1.0 - q[10000])
    assert jump.overshoot == pytest.approx(np.max(q[10000:] - 1.0), rel=1e-12)
    assert jump.overshoot == pytest.approx(0.05 - math.exp(-6.0), abs=1e-3)
    assert jump.overshoot_percent == pytest.approx(100 * jump.overshoot / jump.size)
    assert start.overshoot == 0.0  # from 0.1 down to 0 without passing it


def test_twisting_surface_settles_after_it_reaches():
    t = grid(10.0)
    s = -np.exp(-t) * np.cos(3.0 * t)  # crosses zero, overshoots, decays
    (step,) = metrics.step_responses(t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), s,
                                     s_threshold=0.01)
    # |s| ≤ 0.01 from a few ms before the zero crossing at π/6.
    assert step.reaching_time == pytest.approx(math.pi / 6, abs=0.01)
    assert step.reaching_time == t[np.argmax(np.abs(s) <= 0.01)]
    assert step.surface_overshoot == pytest.approx(np.max(s), rel=1e-9)
    last_out = t[np.nonzero(np.abs(s) > 0.01)[0][-1] + 1]
    assert step.surface_settling_time == pytest.approx(last_out, abs=1e-12)
    assert step.surface_settling_time > 3 * step.reaching_time


def test_never_reached_is_nan():
    t = grid(2.0)
    (step,) = metrics.step_responses(t, t, np.zeros_like(t), t, np.ones_like(t))
    assert math.isnan(step.reaching_time) and math.isnan(step.surface_settling_time)
    assert math.isnan(step.settling_time)


def test_step_times_given_instead_of_detected():
    t = grid(4.0)
    s = np.ones_like(t)
    s[t >= 3.0] = 0.0
    steps = metrics.step_responses(t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), s,
                                   step_times=[1.0, 2.0])
    assert [x.time for x in steps] == [0.0, 1.0, 2.0]
    assert [x.end for x in steps] == [1.0, 2.0, pytest.approx(4.0)]
    # Each segment ends at the next step: s only reaches zero in the last one, 1 s after it.
    assert math.isnan(steps[0].reaching_time) and math.isnan(steps[1].reaching_time)
    assert steps[2].reaching_time == pytest.approx(1.0)


def test_compute_on_a_simulated_run_matches_its_pieces():
    run = simulate(Scenario.paper("csmc", "sines"), steps=4000)
    m = metrics.compute(run, settle=2.0)
    assert m.duration == pytest.approx(4.0, rel=1e-12)
    assert m.rms_error == pytest.approx(math.sqrt(np.mean(run.e[2000:] ** 2)), rel=1e-12)
    assert m.total_variation == pytest.approx(np.sum(np.abs(np.diff(run.delta_p))) / 4.0,
                                              rel=1e-12)
    assert m.peak_delta_p == np.max(np.abs(run.delta_p))
    assert m.over_p0 == pytest.approx(np.count_nonzero(np.abs(run.delta_p) > 400.0) * DT,
                                      rel=1e-9)
    d = m.to_dict()
    assert d["units"]["total_variation"] == "kPa/s" and d["steps"][0]["time"] == 0.0


def test_disturbance_is_f_minus_f0_and_its_derivative():
    q, qdot = np.array([0.5, 1.0, 2.5]), np.array([0.3, -0.2, 0.0])
    qddot = np.array([1.0, -2.0, 0.5])
    true = TABLE_3.perturbed(0.05)
    df, df_dot = metrics.disturbance(q, qdot, qddot, TABLE_3, true)
    np.testing.assert_allclose(df, [0.05 * TABLE_3.f(a, b) for a, b in zip(q, qdot)], rtol=1e-12)
    # d/dt along (q, q̇) = (q0 + q̇ h, q̇0 + q̈ h), within one column (q̇ ≠ 0).
    h = 1e-6
    for j in range(2):
        up = 0.05 * TABLE_3.f(q[j] + qdot[j] * h, qdot[j] + qddot[j] * h)
        down = 0.05 * TABLE_3.f(q[j] - qdot[j] * h, qdot[j] - qddot[j] * h)
        assert df_dot[j] == pytest.approx((up - down) / (2 * h), rel=1e-6)


@pytest.mark.parametrize("kwargs, message", [
    ({"cutoff": 0.0}, r"cutoff = 0\.0: must be finite and > 0"),
    ({"s_threshold": -1.0}, r"s_threshold = -1\.0: must be finite and > 0"),
    ({"settle": math.nan}, r"settle = nan: must be a finite number"),
    ({"p0": -400.0}, r"p0 = -400\.0: must be finite and >= 0"),
])
def test_bad_metric_settings_are_refused(kwargs, message):
    t = grid(1.0)
    run = synthetic_run(t, t, t, t, t)
    with pytest.raises(ValueError, match=message):
        metrics.compute(run, **kwargs)


def test_bad_time_axis_is_refused():
    t = np.array([0.0, 0.002, 0.001, 0.003])
    with pytest.raises(ValueError, match=r"t: must be strictly increasing"):
        metrics.compute(synthetic_run(t, t, t, t, t))
    short = np.array([0.0])
    with pytest.raises(ValueError, match=r"at least 2 samples"):
        metrics.compute(synthetic_run(short, short, short, short, short))
