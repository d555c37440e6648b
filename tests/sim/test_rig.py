"""The rig beyond the paper, as numerics: saturation read as muscle pressures in range, the
pressure lag against its analytic step response, the encoder and the noise against their
parameters, determinism with a seed, and the offline loops (single and batch) running the
same rig with the controller on the measured state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import simulate, simulate_batch
from pam_arm_common.schema import from_parameters
from pam_arm_sim.model import TABLE_2, TABLE_3, BatchModel, rk4_lag_step
from pam_arm_sim.plant import BatchPlant, Plant, PlantConfig
from pam_arm_sim.sensors import BatchSensors, Sensors

ENCODER_12_BIT = 2 * math.pi / 4096
RIG = {"delta_p_limit": 400.0, "pressure_time_constant": 0.02,
       "position_resolution": ENCODER_12_BIT, "position_noise": 1e-4, "velocity_noise": 0.01,
       "noise_seed": 7}


def _rk4_factor(h: float) -> float:
    """RK4's stability polynomial R(−h) = 1 − h + h²/2 − h³/6 + h⁴/24: what one step does to
    the error of a linear decay with dt/τ = h."""
    return 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24


# -- the defaults are the paper ---------------------------------------------------------------


def test_every_rig_parameter_defaults_to_the_paper():
    cfg = PlantConfig()
    assert (cfg.delta_p_limit, cfg.pressure_time_constant, cfg.position_resolution,
            cfg.position_noise, cfg.velocity_noise, cfg.noise_seed) == (0.0, 0.0, 0.0, 0.0, 0.0, 0)
    plant = Plant.from_config(cfg)
    assert plant.sensors.exact
    for dp in (100.0, -250.0, 30.0):
        plant.step(dp)
        # The measured state is the true one, the very floats, and the ΔP acting is the held one.
        assert plant.q_m is plant.q and plant.qdot_m is plant.qdot
        assert plant.acting == plant.applied == dp and plant.pressure == 0.0


@pytest.mark.parametrize("tau, ok", [(0.0, True), (0.0005, False), (0.001, True), (0.02, True)])
def test_a_lag_shorter_than_one_step_is_refused(tau, ok):
    if ok:
        config = from_parameters(PlantConfig, {"pressure_time_constant": tau})
        assert config.pressure_time_constant == tau
    else:
        with pytest.raises(ValueError, match="pressure_time_constant = 0.0005: must be 0"):
            from_parameters(PlantConfig, {"pressure_time_constant": tau})


# -- saturation -------------------------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_at_the_limit_p0_each_muscle_stays_between_0_and_2_p0(tau):
    plant = Plant(TABLE_3, dt=0.001, limit=400.0, time_constant=tau)
    rng = np.random.default_rng(1)
    bicep, tricep, saturated = [], [], []
    for dp in rng.uniform(-900.0, 900.0, 2000):
        plant.step(float(dp))
        p_b, p_t = plant.pressures()
        bicep.append(p_b)
        tricep.append(p_t)
        saturated.append(plant.saturated)
        assert plant.saturated == (abs(dp) > 400.0)
        assert plant.commanded == dp
    for p in (bicep, tricep):
        assert 0.0 <= min(p) and max(p) <= 2 * TABLE_2.P0b
    assert np.array(bicep) + np.array(tricep) == pytest.approx(TABLE_2.P0b + TABLE_2.P0t)
    assert 0.3 < np.mean(saturated) < 0.7


# -- the pressure lag -------------------------------------------------------------------------


def test_the_lag_follows_its_analytic_step_response():
    # ΔP_a(t) = ΔP_c (1 − e^(−t/τ)) from ΔP_a(0) = 0. RK4's global error on it is at most
    # ΔP_c·(t/τ)e^(−t/τ)·h⁴/120 with h = dt/τ: 3e-11 relative for τ = 0.1 s, dt = 1 ms.
    tau, dt, command = 0.1, 0.001, 300.0
    plant = Plant(TABLE_3, dt=dt, time_constant=tau)
    got, t = [], []
    for _ in range(1000):
        plant.step(command)
        got.append(plant.pressure)
        t.append(plant.t)
    exact = command * (1.0 - np.exp(-np.array(t) / tau))
    np.testing.assert_allclose(got, exact, rtol=1e-9, atol=0)
    assert plant.acting == plant.pressure


def test_each_step_of_the_lag_is_one_rk4_step():
    # The distance to the command shrinks by R(−dt/τ) exactly (to rounding) at every step,
    # whatever the arm does: the lag is integrated by the classic RK4, not an exponential.
    tau, dt = 0.02, 0.001
    plant = Plant(TABLE_3, dt=dt, time_constant=tau)
    previous = 0.0
    for command in (500.0, 500.0, -200.0, 0.0, 350.0):
        plant.step(command)
        assert command - plant.pressure == pytest.approx(
            _rk4_factor(dt / tau) * (command - previous), rel=1e-12, abs=1e-11)
        previous = plant.pressure


def test_the_arm_sees_the_applied_pressure():
    # The three states together against an adaptive solver: the arm's motion is that of
    # q̈ = f(q, q̇) + b·ΔP_a, not of the command, and differs from it by far more. Started
    # moving up (q̇ > 0 throughout), so that f keeps one column and stays smooth.
    model, tau, dt, command, n = TABLE_3.perturbed(0.05), 0.02, 0.001, 700.0, 200
    plant = Plant(model, q0=math.pi / 2, qdot0=0.5, dt=dt, time_constant=tau)
    for _ in range(n):
        plant.step(command)

    def rhs(_, x):
        return [x[1], model.acceleration(x[0], x[1], x[2]), (command - x[2]) / tau]

    ref = solve_ivp(rhs, (0.0, n * dt), [math.pi / 2, 0.5, 0.0], method="DOP853", rtol=1e-12,
                    atol=1e-13).y[:, -1]
    assert plant.q == pytest.approx(ref[0], abs=1e-10)
    assert plant.qdot == pytest.approx(ref[1], abs=1e-9)
    # RK4's own error on the lag, ΔP_c·(t/τ)e^(−t/τ)·h⁴/120 = 1.6e-8 kPa here (h = 0.05).
    assert plant.pressure == pytest.approx(ref[2], abs=3e-8)
    unlagged = Plant(model, q0=math.pi / 2, qdot0=0.5, dt=dt)
    for _ in range(n):
        unlagged.step(command)
    assert abs(unlagged.q - plant.q) > 1e-3
    # The torque is the one the applied pressure makes.
    assert plant.torque == model.torque(plant.q, plant.qdot, plant.pressure)


def test_the_lag_on_arrays_gives_the_floats_of_the_single_run():
    model = TABLE_3.perturbed(0.05)
    batch = BatchModel(TABLE_3, np.full((8, 2), 1.05))
    q, qdot, p = np.array([0.5, 2.0]), np.array([-0.5, 0.5]), np.array([10.0, -300.0])
    out = rk4_lag_step(batch.acceleration, q, qdot, p, np.array([900.0, 0.0]), 0.02, 0.001)
    for j, c in enumerate((900.0, 0.0)):
        single = rk4_lag_step(model.acceleration, float(q[j]), float(qdot[j]), float(p[j]), c,
                              0.02, 0.001)
        for a, b in zip(out, single):
            assert a[j] == pytest.approx(b, rel=1e-13, abs=1e-14)


# -- sensors ----------------------------------------------------------------------------------


def test_the_encoder_rounds_to_its_resolution():
    plant = Plant(TABLE_3, q0=1.0, dt=0.001, sensors=Sensors(resolution=ENCODER_12_BIT))
    counts, errors = [], []
    for k in range(3000):
        plant.step(400.0 * math.sin(k / 300.0))
        ticks = plant.q_m / ENCODER_12_BIT
        counts.append(ticks)
        errors.append(plant.q_m - plant.q)
        assert plant.qdot_m == plant.qdot  # the velocity has no encoder
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
    assert np.max(np.abs(errors)) <= ENCODER_12_BIT / 2 * (1 + 1e-12)
    # The arm moved through many steps of the encoder, and the error spread across one step.
    assert len(set(np.round(counts))) > 50
    assert np.std(errors) == pytest.approx(ENCODER_12_BIT / math.sqrt(12), rel=0.1)


def test_the_noise_has_the_stds_of_its_parameters_and_no_structure():
    sigma_q, sigma_v, n = 2e-3, 0.05, 40_000
    sensors = Sensors(position_noise=sigma_q, velocity_noise=sigma_v, seed=3)
    q_m, v_m = np.array([sensors.measure(1.0, -0.5) for _ in range(n)]).T
    n_q, n_v = (q_m - 1.0) / sigma_q, (v_m + 0.5) / sigma_v
    for z in (n_q, n_v):
        assert abs(z.mean()) < 4 / math.sqrt(n)
        assert z.std() == pytest.approx(1.0, abs=4 / math.sqrt(2 * n))
        assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 4 / math.sqrt(n)  # white
    assert abs(np.corrcoef(n_q, n_v)[0, 1]) < 4 / math.sqrt(n)  # independent


def test_the_noise_is_a_function_of_its_seed():
    def stream(seed):
        s = Sensors(position_noise=1e-3, velocity_noise=1e-2, seed=seed)
        return [s.measure(0.0, 0.0) for _ in range(5000)]  # past one block of draws

    assert stream(11) == stream(11)
    assert stream(11) != stream(12)


# -- the offline loop runs the rig ------------------------------------------------------------


def _rig_scenario(law: str = "sta", **plant) -> Scenario:
    return Scenario.paper(law, "steps").with_parameters(
        plant={**RIG, **plant}, reference={"steps.times": [0.0, 1.0]})


def test_the_controller_sees_the_measured_state_and_the_run_keeps_the_truth():
    run = simulate(_rig_scenario(), steps=2000)
    np.testing.assert_array_equal(run.e, run.q_measured - run.q_d)
    assert 0 < np.max(np.abs(run.q_measured - run.q)) < ENCODER_12_BIT / 2 + 6e-4
    assert np.std(run.qdot_measured - run.qdot) == pytest.approx(0.01, rel=0.1)
    # The applied ΔP lags the (clipped) command and stays within the limit.
    assert run.acting[0] == 0.0 and np.max(np.abs(run.acting)) <= 400.0
    assert np.max(np.abs(run.applied)) == 400.0
    assert run.tau[5] == pytest.approx(TABLE_3.perturbed(0.05).torque(
        run.q[5], run.qdot[5], run.acting[5]), rel=1e-12)


def test_a_run_with_noise_is_deterministic_and_its_seed_matters():
    a, b = simulate(_rig_scenario(), steps=1500), simulate(_rig_scenario(), steps=1500)
    c = simulate(_rig_scenario(noise_seed=8), steps=1500)
    for name in ("q", "q_measured", "qdot_measured", "delta_p", "acting"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.q_measured, c.q_measured)


@pytest.mark.parametrize("law", ["csmc", "sta"])
def test_the_batch_runs_the_same_rig_as_the_single_run(law):
    # Noise aside (a batch draws R pairs a step, see BatchSensors), one run of a batch is the
    # single run: limit, lag and encoder through the very same input path.
    scenario = _rig_scenario(law, position_noise=0.0, velocity_noise=0.0)
    batch = simulate_batch(scenario, factors=np.full((8, 1), 1.05), steps=3000, settle=0.5)
    run = simulate(scenario, steps=3000)
    single = metrics.compute(run, settle=0.5)
    for name in ("total_variation", "peak_delta_p", "over_p0"):
        assert getattr(batch, name)[0] == pytest.approx(getattr(single, name), rel=1e-12), name
    # The batch scores the true error, not the controller's measured one.
    true_error = np.abs(run.q - run.q_d)[run.t >= 0.5]
    assert batch.max_error[0] == pytest.approx(true_error.max(), rel=1e-12)
    assert batch.rms_error[0] == pytest.approx(np.sqrt(np.mean(true_error**2)), rel=1e-12)
    assert batch.rms_error[0] != pytest.approx(single.rms_error, rel=1e-9)


def test_the_batch_plant_lags_measures_and_keeps_runs_apart():
    sensors = BatchSensors(3, ENCODER_12_BIT, 1e-4, 0.01, seed=5)
    plant = BatchPlant(BatchModel(TABLE_3, np.ones((8, 3))), 3, dt=0.001, limit=400.0,
                       time_constant=0.02, sensors=sensors)
    assert plant.q_m.shape == plant.qdot_m.shape == (3,)
    single = Plant(TABLE_3, dt=0.001, limit=400.0, time_constant=0.02)
    for dp in (900.0, 100.0, -50.0):
        plant.step(np.array([dp, 0.0, -dp]))
        single.step(dp)
        assert plant.pressure[0] == pytest.approx(single.pressure, rel=1e-13)
        assert plant.q[0] == pytest.approx(single.q, rel=1e-13)
        assert list(plant.saturated) == [dp > 400, False, dp > 400]
    assert len(set(plant.qdot_m - plant.qdot)) == 3  # noise of its own for each run


def test_the_sensors_can_change_between_steps_and_the_stream_goes_on():
    plant = Plant(TABLE_3, dt=0.001, sensors=Sensors(seed=4))
    plant.step(100.0)
    assert not plant.sensing and plant.q_m is plant.q
    plant.set_sensors(ENCODER_12_BIT, 0.0, 0.02)
    plant.step(100.0)
    assert plant.sensing and plant.q_m == ENCODER_12_BIT * round(plant.q / ENCODER_12_BIT)
    first = plant.qdot_m - plant.qdot
    assert first == pytest.approx(0.02 * np.random.default_rng(4).standard_normal(2)[1],
                                  rel=1e-9)
    with pytest.raises(ValueError, match="velocity_noise = -1.0"):
        plant.set_sensors(0.0, 0.0, -1.0)
    assert plant.sensors.resolution == ENCODER_12_BIT  # a refused change changes nothing
    plant.set_sensors(0.0, 0.0, 0.0)
    plant.step(100.0)
    assert not plant.sensing and plant.qdot_m is plant.qdot
