"""The closed loop offline (pam_arm_analysis.loop.simulate): the paper's scenarios, batch =
single runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.scenarios import PAPER_SCENARIOS, Scenario
from pam_arm_analysis.loop.simulate import BatchResult, draw_factors, simulate, simulate_batch
from pam_arm_control.controller import SlidingModeController
from pam_arm_control.law import Csmc
from pam_arm_reference.trajectories import Sines, Steps
from pam_arm_sim.model import TABLE_3, rk4_step

TRUE = TABLE_3.perturbed(0.05)


def _step(m: metrics.Metrics, t: float) -> metrics.StepResponse:
    (found,) = [s for s in m.steps if s.time == t]
    return found


def _max_disturbance(run, window: slice) -> float:
    qddot = np.array([TRUE.acceleration(q, v, dp) for q, v, dp in
                      zip(run.q[window], run.qdot[window], run.delta_p[window])])
    df, _ = metrics.disturbance(run.q[window], run.qdot[window], qddot, TABLE_3, TRUE)
    return float(np.max(np.abs(df)))


# -- the paper's scenarios --------------------------------------------------------------------


def test_paper_scenarios_are_the_four_of_section_4():
    names = [s.name for s in PAPER_SCENARIOS]
    assert names == ["csmc_sines", "sta_sines", "csmc_steps", "sta_steps"]
    for s in PAPER_SCENARIOS:
        assert (s.plant.initial_position, s.plant.initial_velocity) == (1.0, 0.0)
        assert (s.plant.uncertainty, s.plant.dt, s.plant.delta_p_limit) == (0.05, 0.001, 0.0)
        assert s.plant.duration == {"sines": 100.0, "steps": 60.0}[s.reference.profile]
        assert (s.controller.surface_slope, s.controller.csmc_gain, s.controller.sta_gain,
                s.controller.sta_integral_gain, s.controller.sta_exponent) == (1, 1, 2, 1, 0.5)


def test_on_the_sines_sta_chatters_less_than_1_50_of_csmc_and_tracks_better(paper_run):
    csmc, sta = (metrics.compute(paper_run(n)) for n in ("csmc_sines", "sta_sines"))
    assert sta.total_variation < csmc.total_variation / 50.0
    assert sta.high_frequency_share < csmc.high_frequency_share / 50.0
    assert sta.rms_error < csmc.rms_error
    # The CSMC's chattering is the relay's: flips of 2k/b ≈ 103 kPa, hundreds per second.
    flips = np.abs(np.diff(paper_run("csmc_sines").delta_p)) > 1.5 / TABLE_3.b
    assert np.count_nonzero(flips) / 100.0 > 100.0


def test_csmc_reaching_time_after_the_100_degree_step(paper_run):
    run = paper_run("csmc_steps")
    m = metrics.compute(run)
    step = _step(m, 20.0)
    assert step.s0 == pytest.approx(-math.radians(100.0), rel=1e-3)
    # docs/paper.md: about 2.6 s with λ = 1; the paper's Fig. 18: "around three seconds".
    assert 2.5 < step.reaching_time < 2.7
    # Eq. 26 in the reaching phase: ṡ = Δf + k (s < 0), with |Δf| ≤ D along the way.
    k20, reach = 20000, 20000 + round(step.reaching_time / run.dt)
    d = _max_disturbance(run, slice(k20, reach))
    assert d < 1.0  # eq. 28 holds along the way
    assert (abs(step.s0) - m.s_threshold) / (1.0 + d) <= step.reaching_time
    assert step.reaching_time <= abs(step.s0) / (1.0 - d)
    # ... and exactly: s gains Σ (Δf + u_sw)·dt, since u_eq cancels f0 (eq. 25).
    qddot = np.array([TRUE.acceleration(q, v, dp) for q, v, dp in
                      zip(run.q[k20:reach], run.qdot[k20:reach], run.delta_p[k20:reach])])
    df, _ = metrics.disturbance(run.q[k20:reach], run.qdot[k20:reach], qddot, TABLE_3, TRUE)
    gained = np.sum((df + run.u_sw[k20:reach]) * run.dt)
    assert gained == pytest.approx(run.s[reach] - run.s[k20], rel=1e-2)
    # Once reached, s stays in the relay's band: the sliding of Fig. 17.
    assert step.surface_settling_time == step.reaching_time
    assert step.surface_overshoot < 2 * 1.0 * run.dt


def test_csmc_reaching_time_from_the_start(paper_run):
    run = paper_run("csmc_steps")
    step = _step(metrics.compute(run), 0.0)
    # e(0) = 1 rad − 50° = 0.127 rad, not the "e = 1" of the text (docs/paper.md).
    assert step.s0 == pytest.approx(1.0 - math.radians(50.0), abs=1e-6)
    d = _max_disturbance(run, slice(0, 200))
    assert (step.s0 - 0.01) / (1.0 + d) <= step.reaching_time <= step.s0 / (1.0 - d)


def test_sta_reaches_first_then_twists_and_settles_after_csmc(paper_run):
    csmc, sta = (_step(metrics.compute(paper_run(n)), 20.0) for n in ("csmc_steps", "sta_steps"))
    s0 = abs(sta.s0)
    # |ṡ| ≤ D + λ√|s0| + W·t while |s| ≤ |s0| and z grows at W: the earliest possible reach
    # solves T(D + λ√|s0|) + W T²/2 = |s0| − threshold, with D < 1 (eq. 28).
    a, b, c = 0.5, 1.0 + 2.0 * math.sqrt(s0), -(s0 - 0.01)
    earliest = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert earliest <= sta.reaching_time < csmc.reaching_time
    # The twisting: s overshoots zero and comes back; at zero for good only after the CSMC.
    assert sta.surface_overshoot > 0.1
    assert csmc.reaching_time < sta.surface_settling_time < csmc.reaching_time + 1.0


def test_step_overshoot_is_small_on_the_surface(paper_run):
    # On s = 0, ė = −λe: no overshoot once sliding. The CSMC overshoots by the relay's band
    # only; the STA by its twisting.
    csmc, sta = (_step(metrics.compute(paper_run(n)), 20.0) for n in ("csmc_steps", "sta_steps"))
    assert csmc.overshoot_percent < 0.1
    assert 0.5 < sta.overshoot_percent < 5.0


def test_delta_p_goes_past_what_a_muscle_can_do(paper_run):
    # docs/paper.md: no limit in the paper, |ΔP| reaches about 900 kPa > P0 = 400 kPa.
    for name in ("csmc_sines", "sta_sines", "csmc_steps", "sta_steps"):
        m = metrics.compute(paper_run(name))
        assert 850.0 < m.peak_delta_p < 1000.0
        assert m.over_p0 > 0.5 * m.duration


# -- the loop is what the nodes do ------------------------------------------------------------


def test_run_signals_are_consistent_and_in_lockstep_order():
    run = simulate(Scenario.paper("csmc", "steps"), steps=3000)
    np.testing.assert_array_equal(run.e, run.q - run.q_d)
    np.testing.assert_array_equal(run.e_dot, run.qdot - run.qdot_d)
    np.testing.assert_allclose(run.s, run.e_dot + 1.0 * run.e, rtol=0, atol=1e-15)
    np.testing.assert_allclose(run.delta_p, (run.u_eq + run.u_sw) / TABLE_3.b, rtol=1e-15)
    np.testing.assert_array_equal(run.applied, run.delta_p)
    np.testing.assert_array_equal(run.t, np.arange(3000) * 1e6 / 1e9)
    controller = SlidingModeController(TABLE_3, Csmc(1.0), 1.0)
    ref = Steps()
    for k in (0, 1, 1234, 2998):
        # ΔP_k from the state and the reference at t_k, then held over [t_k, t_k+1].
        assert controller.update(run.q[k], run.qdot[k], *ref(run.t[k]), 0.001)[5] == run.delta_p[k]
        assert rk4_step(TRUE.acceleration, run.q[k], run.qdot[k], run.delta_p[k], 0.001) == (
            run.q[k + 1], run.qdot[k + 1])
        acting = run.applied[k - 1] if k else 0.0
        assert run.tau[k] == pytest.approx(TRUE.torque(run.q[k], run.qdot[k], acting), rel=1e-12)


def test_simulate_is_deterministic():
    a = simulate(Scenario.paper("sta", "sines"), steps=2000)
    b = simulate(Scenario.paper("sta", "sines"), steps=2000)
    for name in ("q", "qdot", "delta_p", "s", "tau"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_run_records_the_parameters_and_the_law():
    run = simulate(Scenario.paper("sta", "sines").with_parameters(controller={"sta.gain": 3.0}),
                   steps=10)
    assert run.parameters["pam_arm_controller"]["sta.gain"] == 3.0
    assert run.parameters["pam_arm_reference"]["profile"] == "sines"
    np.testing.assert_array_equal(run.law, 1)


# -- batch = single runs ----------------------------------------------------------------------

BATCH_FIELDS = ("rms_error", "max_error", "total_variation", "peak_delta_p", "over_p0")


@pytest.mark.parametrize("law", ["csmc", "sta"])
@pytest.mark.parametrize("profile", ["sines", "steps"])
def test_batch_with_factors_1_plus_u_reproduces_simulate(law, profile):
    # The steps are brought forward to 2 s so that a short run has a jump in it.
    scenario = Scenario.paper(law, profile).with_parameters(
        reference={"steps.times": [0.0, 2.0]})
    steps = 5000
    uncertainties = (0.05, -0.03)
    factors = np.array([[1.0 + u for u in uncertainties]] * 8)
    batch = simulate_batch(scenario, factors=factors, steps=steps, settle=2.0)
    for j, u in enumerate(uncertainties):
        single = metrics.compute(simulate(scenario.with_parameters(plant={"uncertainty": u}),
                                          steps=steps), settle=2.0)
        for name in BATCH_FIELDS:
            assert getattr(batch, name)[j] == pytest.approx(getattr(single, name), rel=1e-12), name


@pytest.mark.parametrize("law", ["csmc", "sta"])
def test_batch_goes_through_the_plants_input_and_the_controllers_own_model(law):
    # The controller cancels the f0 of its own model (here not the plant's), and the commands
    # go through the plant's delay line and limit: once each written, shared by both loops.
    scenario = Scenario.paper(law, "sines").with_parameters(
        plant={"command_delay": 0.003, "delta_p_limit": 700.0},
        controller={"model": "physical"})
    batch = simulate_batch(scenario, factors=np.full((8, 1), 1.05), steps=4000, settle=1.0)
    single = metrics.compute(simulate(scenario, steps=4000), settle=1.0)
    for name in BATCH_FIELDS:
        assert getattr(batch, name)[0] == pytest.approx(getattr(single, name), rel=1e-12), name
    # Had the batch cancelled the plant's model instead, it would differ by far more.
    wrong = simulate_batch(scenario.with_parameters(controller={"model": "paper"}),
                           factors=np.full((8, 1), 1.05), steps=4000, settle=1.0)
    assert abs(wrong.rms_error[0] - single.rms_error) > 1e-6


def test_a_batch_refuses_a_bad_command_as_the_plant_does():
    from pam_arm_sim.model import BatchModel, preset
    from pam_arm_sim.plant import BatchPlant, Plant

    commands = [10.0, math.nan, 2e4, -30.0, math.inf]
    single = Plant(preset("paper"), limit=20.0, delay_steps=1)
    batch = BatchPlant(BatchModel(preset("paper"), np.ones((8, 2))), 2, limit=20.0,
                       delay_steps=1)
    for dp in commands:
        single.step(dp)
        batch.step(np.array([dp, 10.0]))
        applied = np.broadcast_to(batch.applied, (2,))  # the delay line starts with 0.0
        assert applied[0] == single.applied and batch.q[0] == single.q
    assert single.rejected == 3 and list(batch.rejected) == [3, 0]
    assert batch.last_good[0] == single.last_good == -30.0


def test_batch_runs_do_not_interact():
    scenario = Scenario.paper("sta", "sines")
    factors = draw_factors(3, 0.05, seed=7)
    together = simulate_batch(scenario, factors=factors, steps=3000, settle=1.0)
    for j in range(3):
        alone = simulate_batch(scenario, factors=factors[:, [j]], steps=3000, settle=1.0)
        for name in BATCH_FIELDS:
            assert getattr(alone, name)[0] == getattr(together, name)[j]


def test_draw_factors_is_seeded_and_within_the_uncertainty():
    a, b = draw_factors(500, 0.05, seed=3), draw_factors(500, 0.05, seed=3)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (8, 500)
    assert np.all(np.abs(a - 1.0) <= 0.05)
    assert np.max(np.abs(a - 1.0)) > 0.049  # it does use the whole range
    assert not np.array_equal(a, draw_factors(500, 0.05, seed=4))


def test_batch_summary_is_the_median_p95_and_worst_of_each_metric():
    ones = np.ones(5)
    result = BatchResult(factors=np.ones((8, 5)), settle=0.0,
                         rms_error=np.array([4.0, 1.0, 100.0, 3.0, 2.0]), max_error=ones,
                         total_variation=np.array([0.0, 0.0, 1.0, 1.0, 1.0]),
                         peak_delta_p=ones, over_p0=ones)
    summary = result.summary()
    # By hand: sorted 1, 2, 3, 4, 100; the 95th percentile lies 0.8 of the way from 4 to 100.
    assert summary["rms_error"] == {"median": 3.0, "p95": pytest.approx(80.8), "max": 100.0}
    assert summary["total_variation"] == {"median": 1.0, "p95": 1.0, "max": 1.0}


# -- bad input --------------------------------------------------------------------------------


def test_simulate_needs_a_length():
    with pytest.raises(ValueError, match=r"steps = 0: give a duration > 0"):
        simulate(Scenario())  # default duration 0 = run on


@pytest.mark.parametrize("change, message", [
    ({"plant": {"dt": 0.0}}, r"dt = 0\.0: must be finite and >= 1e-06"),
    ({"plant": {"initial_position": math.nan}}, r"initial_position = nan: must be finite"),
    ({"controller": {"csmc.gain": -1.0}}, r"csmc\.gain = -1\.0: must be finite and >= 0"),
    ({"controller": {"sta.exponent": 0.0}}, r"sta\.exponent = 0\.0: must be finite and > 0"),
    ({"controller": {"sta.gian": 1.0}}, r"unknown parameter\(s\) sta\.gian"),
    ({"plant": {"model": "nope"}}, r"model = 'nope': must be one of paper, physical"),
    ({"reference": {"steps.times": [0.0]}},
     r"steps\.positions = .*: must have as many entries as steps\.times \(1\)"),
])
def test_scenario_refuses_bad_parameters(change, message):
    with pytest.raises(ValueError, match=message):
        Scenario.paper("csmc", "steps").with_parameters(**change)


def test_sines_reference_used_by_the_runs():
    run = simulate(Scenario.paper("csmc", "sines"), steps=5)
    np.testing.assert_array_equal(run.q_d, [Sines()(t)[0] for t in run.t])
