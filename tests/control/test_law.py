"""The sliding-mode laws of section 3 (pam_arm_control.law): eq. 19, 23-26, 29, 30."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from pam_arm_analysis.loop.simulate import Scenario, simulate
from pam_arm_control.conditions import sta_conditions
from pam_arm_control.controller import SlidingModeController
from pam_arm_control.law import ControllerConfig, Csmc, SuperTwisting, make_law
from pam_arm_control.nonlinearities import sign
from pam_arm_reference.trajectories import Sines
from pam_arm_sim.model import TABLE_3, BatchModel

B = 0.019355  # Table 3 [rad/s² per kPa]
#: Hand-computed from Table 3 at q = 1.2 rad, q̇ = 0.3 rad/s ("q̇ > 0" column):
#: f0 = δ1·1.2³ + δ2·1.2² + δ3·1.2 + δ4·0.3³ + δ5·0.3² + δ6·0.3 + δ7·cos 1.2 + δ8.
F0 = -6.9097786240299
#: The reference q_d = 1, q̇_d = 0.1, q̈_d = −0.2, so e = 0.2, ė = 0.2, s = 0.4 (λ = 1) and
#: u_eq = −f0 + q̈_d − λė = 6.9097786240299 − 0.2 − 0.2.
STATE = dict(q=1.2, qdot=0.3, q_d=1.0, qdot_d=0.1, qddot_d=-0.2)
U_EQ = 6.5097786240299


def update(controller, dt=0.001, **overrides):
    x = {**STATE, **overrides}
    return controller.update(x["q"], x["qdot"], x["q_d"], x["qdot_d"], x["qddot_d"], dt)


def test_sign_of_zero_is_zero_on_floats_and_arrays():
    assert (sign(2.5), sign(-1e-300), sign(0.0), sign(-0.0)) == (1.0, -1.0, 0.0, 0.0)
    np.testing.assert_array_equal(sign(np.array([-3.0, 0.0, 4.0, np.nan])), [-1, 0, 1, 0])


def test_csmc_by_hand():
    controller = SlidingModeController(TABLE_3, Csmc(1.0), surface_slope=1.0)
    e, e_dot, s, u_eq, u_sw, dp = update(controller)
    assert (e, e_dot, s) == pytest.approx((0.2, 0.2, 0.4), rel=1e-12)
    assert u_eq == pytest.approx(U_EQ, rel=1e-12)
    assert u_sw == -1.0  # −k sign(s), eq. 26
    assert dp == pytest.approx((U_EQ - 1.0) / B, rel=1e-12)  # eq. 23
    assert dp == pytest.approx(284.6695233288504, rel=1e-12)


def test_csmc_switching_term_by_the_sign_of_s_with_gain_and_slope():
    controller = SlidingModeController(TABLE_3, Csmc(2.5), surface_slope=3.0)
    # e = −0.2, ė = 0.3: s = 0.3 + 3·(−0.2) = −0.3 < 0, so u_sw = +k.
    e, e_dot, s, u_eq, u_sw, dp = update(controller, q=0.8, qdot=0.4)
    assert s == pytest.approx(-0.3, rel=1e-12)
    assert u_sw == 2.5
    assert u_eq == pytest.approx(-TABLE_3.f(0.8, 0.4) - 0.2 - 3.0 * 0.3, rel=1e-12)
    # On the surface exactly (ė = 0.75 = −3·(−0.25), all exact in binary), sign(0) = 0: no
    # switching term.
    _, _, s, _, u_sw, _ = update(controller, q=0.75, qdot=1.0, qdot_d=0.25)
    assert s == 0.0 and u_sw == 0.0


def test_sta_by_hand_first_step():
    controller = SlidingModeController(TABLE_3, SuperTwisting(2.0, 1.0, 0.5), surface_slope=1.0)
    *_, u_eq, u_sw, dp = update(controller)
    # z_0 = 0, so u_sw = −λ|s|^ρ sign(s) = −2·√0.4.
    assert u_sw == pytest.approx(-2.0 * math.sqrt(0.4), rel=1e-14)
    assert u_sw == pytest.approx(-1.2649110640673515, rel=1e-14)
    assert dp == pytest.approx(270.98256574335045, rel=1e-12)


def test_sta_integral_over_several_steps():
    # z_{k+1} = z_k − W sign(s_k) dt, u_sw,k = −λ|s_k|^ρ sign(s_k) + z_k (docs/contracts.md);
    # the dt of a call is the time since the previous one, so it multiplies the previous s.
    law = SuperTwisting(gain=1.5, integral_gain=4.0, exponent=0.5)
    surfaces = [0.25, -0.09, 0.0, 0.04, 0.04, -1.0]
    steps = [0.01, 0.01, 0.02, 0.01, 0.005, 0.01]
    # By hand: z_0 = 0; 0 − 4·(+1)·0.01 = −0.04; −0.04 − 4·(−1)·0.02 = 0.04;
    # 0.04 − 4·0·0.01 = 0.04; 0.04 − 4·(+1)·0.005 = 0.02; 0.02 − 4·(+1)·0.01 = −0.02.
    z = [0.0, -0.04, 0.04, 0.04, 0.02, -0.02]
    proportional = [-1.5 * 0.5, 1.5 * 0.3, 0.0, -1.5 * 0.2, -1.5 * 0.2, 1.5 * 1.0]
    for s, dt, zk, pk in zip(surfaces, steps, z, proportional):
        assert law.switching(s, dt) == pytest.approx(pk + zk, abs=1e-15)
        assert law.integral == pytest.approx(zk, abs=1e-15)


def test_sta_exponent_other_than_one_half():
    law = SuperTwisting(gain=2.0, integral_gain=1.0, exponent=0.25)
    assert law.switching(-0.0625, 0.001) == pytest.approx(2.0 * 0.5, rel=1e-14)


def test_sta_on_arrays_equals_floats():
    s = np.array([0.3, -0.2, 0.0, 1e-6])
    batch = SuperTwisting(2.0, 1.0, 0.5)
    singles = [SuperTwisting(2.0, 1.0, 0.5) for _ in s]
    for step in range(3):
        out = batch.switching(s * (1 - step), 0.001)
        for j, law in enumerate(singles):
            assert out[j] == pytest.approx(law.switching(float(s[j] * (1 - step)), 0.001),
                                           rel=1e-14, abs=1e-300)


def test_controller_on_batch_model_equals_floats():
    batch = SlidingModeController(BatchModel(TABLE_3, np.ones((8, 1))), Csmc(1.0), 1.0)
    single = SlidingModeController(TABLE_3, Csmc(1.0), 1.0)
    q, qdot = np.array([1.2, 0.5]), np.array([0.3, -0.3])
    out = batch.update(q, qdot, 1.0, 0.1, -0.2, 0.001)
    for j in range(2):
        expected = single.update(float(q[j]), float(qdot[j]), 1.0, 0.1, -0.2, 0.001)
        np.testing.assert_allclose([x[j] for x in out], expected, rtol=1e-13)


def test_reset_clears_the_integral():
    controller = SlidingModeController(TABLE_3, SuperTwisting(), 1.0)
    for _ in range(5):
        update(controller, dt=0.1)
    assert controller.law.integral != 0.0
    controller.reset()
    fresh = SlidingModeController(TABLE_3, SuperTwisting(), 1.0)
    assert update(controller) == update(fresh)


# -- bumpless switching -----------------------------------------------------------------------

SWITCH = 15000  # after 15 s: both laws are sliding on the sines by then
RELAY_FLIP = 2.0 * 1.0 / B  # 2k/b ≈ 103 kPa: what the CSMC's ΔP does every few steps


def _switched(first: str, second, handover=None):
    """The sines with the law swapped at step SWITCH, as a parameter change would; returns
    the run and what the controller held just before the switch."""
    scenario = Scenario.paper(first, "sines")
    held = {}

    def on_step(k, controller, plant):
        if k == SWITCH:
            held.update(u_sw_mean=controller.u_sw_mean, s=controller._s)
            law = second()
            if handover is None:
                controller.switch(law)
            else:
                law.reset(handover(controller), controller._s)
                controller.law = law

    return simulate(scenario, steps=SWITCH + 5000, on_step=on_step), held


def test_switch_csmc_to_sta_starts_the_integral_at_the_mean_switching_term():
    run, held = _switched("csmc", lambda: SuperTwisting(2.0, 1.0, 0.5))
    k = SWITCH
    assert run.law[k - 1] == 0 and run.law[k] == 1
    # The relay averages to the equivalent control −Δf (eq. 25-28), here ≈ −0.36 rad/s²,
    # and the controller's mean switching term ū_sw tracks it.
    assert abs(held["u_sw_mean"]) < 0.9
    assert held["u_sw_mean"] == pytest.approx(np.mean(run.u_sw[k - 50:k]), abs=0.1)
    # The STA starts where its output at the last s is ū_sw: its first output differs from ū_sw
    # only by the change of the proportional term over one step.
    s0, s1 = run.s[k - 1], run.s[k]
    assert held["s"] == s0
    expected = held["u_sw_mean"] + 2.0 * (math.sqrt(abs(s0)) * np.sign(s0)
                                          - math.sqrt(abs(s1)) * np.sign(s1))
    assert run.u_sw[k] == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_switch_csmc_to_sta_is_bumpless():
    # "Bumpless" from a relay: ΔP at the switch moves from the relay's last extreme to its mean,
    # less than one of the relay's own flips, and is continuous from then on; the tracking
    # shows no transient (e and s stay as small as under the CSMC).
    run, _ = _switched("csmc", lambda: SuperTwisting(2.0, 1.0, 0.5))
    k = SWITCH
    assert np.max(np.abs(np.diff(run.delta_p[k - 1000:k]))) > 0.9 * RELAY_FLIP
    assert abs(run.delta_p[k] - run.delta_p[k - 1]) < 0.5 * RELAY_FLIP
    assert np.max(np.abs(np.diff(run.delta_p[k:]))) < 0.05 * RELAY_FLIP
    before = np.max(np.abs(run.e[k - 5000:k]))
    assert np.max(np.abs(run.e[k:])) <= 1.1 * before
    assert np.max(np.abs(run.s[k:])) < 0.005  # never leaves the relay's band: no reaching
    assert np.max(np.abs(run.s[-1000:])) < 1e-4  # and then second-order sliding


def test_handing_over_the_last_relay_value_instead_would_bump_the_tracking():
    # Why the mean: the last u_sw is ±k, up to k + |Δf| away from the equivalent control, and
    # an integral started there takes about a second at rate W to get back.
    mean, _ = _switched("csmc", lambda: SuperTwisting(2.0, 1.0, 0.5))
    last, _ = _switched("csmc", lambda: SuperTwisting(2.0, 1.0, 0.5),
                        handover=lambda controller: float(np.sign(controller._s)) * -1.0)
    k = SWITCH
    assert np.max(np.abs(last.e[k:])) > 10.0 * np.max(np.abs(mean.e[k:]))


def test_switch_sta_to_csmc_is_what_a_csmc_would_do_and_stays_sliding():
    # The relay has no state: "bumpless" can only mean that nothing carried over from the STA
    # shows after the switch. Its first output is what a CSMC that had run all along would
    # give at that state, the jump of ΔP at the switch is at most one relay flip 2k/b (the
    # STA's u_sw ≈ −Δf is within ±k while sliding), and s never leaves the relay's band:
    # no new reaching phase.
    run, _ = _switched("sta", lambda: Csmc(1.0))
    k = SWITCH
    assert run.law[k - 1] == 1 and run.law[k] == 0
    fresh = SlidingModeController(TABLE_3, Csmc(1.0), 1.0)
    reference = Sines()(run.t[k])
    expected = fresh.update(run.q[k], run.qdot[k], *reference, 0.001)
    assert (run.s[k], run.u_sw[k], run.delta_p[k]) == (expected[2], expected[4], expected[5])
    assert abs(run.u_sw[k - 1]) < 1.0
    jump = abs(run.delta_p[k] - run.delta_p[k - 1])
    assert jump <= (abs(run.u_sw[k - 1]) + 1.0) / B + 1e-9
    assert jump < RELAY_FLIP
    assert np.max(np.abs(run.s[k:])) < 0.005  # the relay's band (≈ 2 k·dt), no reaching
    reference_run = simulate(Scenario.paper("csmc", "sines"), steps=SWITCH + 5000)
    assert np.max(np.abs(run.e[k:])) <= 1.1 * np.max(np.abs(reference_run.e[k:]))


# -- eq. 30 -----------------------------------------------------------------------------------


def test_eq30_bounds_for_the_papers_constants_and_a_warning_for_lambda_2():
    with pytest.warns(UserWarning, match=r"eq\. 30: .*λ² = 4\.0000 < 9\.0535"):
        result = sta_conditions(SuperTwisting(2.0, 1.0, 0.5))
    assert result.W_min == pytest.approx(0.5556, abs=5e-5)
    assert result.lambda_squared_min == pytest.approx(9.0535, abs=5e-5)
    assert result.lambda_min == pytest.approx(3.009, abs=5e-4)
    assert (result.W_ok, result.lambda_ok, result.rho_ok, result.satisfied) == (
        True, False, True, False)
    # The paper's 3.6885 is 4ΦΓM²/Γm⁴ = 4·0.5·1.1²/0.9⁴ (docs/paper.md), not the printed formula.


def test_eq30_holds_without_warning_for_lambda_above_the_bound():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = sta_conditions(SuperTwisting(3.01, 1.0, 0.5))
    assert result.satisfied


def test_eq30_fails_on_W_at_or_below_phi():
    with pytest.warns(UserWarning, match=r"W = 0\.5 <= Φ/Γm = 0\.5556"):
        result = sta_conditions(SuperTwisting(10.0, 0.5, 0.5))
    assert not result.W_ok and math.isinf(result.lambda_squared_min)


def test_eq30_with_other_bounds():
    result = sta_conditions(SuperTwisting(3.0, 2.0, 0.5), phi=1.0, gamma_min=1.0,
                            gamma_max=1.0, warn=False)
    # 4·1·1·(2 + 1)/(1·1·(2 − 1)) = 12.
    assert result.lambda_squared_min == pytest.approx(12.0, rel=1e-14)
    assert not result.lambda_ok


# -- configuration and bad input --------------------------------------------------------------


def test_config_makes_the_law_it_names():
    sta = make_law(ControllerConfig(law="sta", sta_gain=3.0, sta_integral_gain=1.5,
                                    sta_exponent=0.4))
    assert isinstance(sta, SuperTwisting)
    assert (sta.gain, sta.integral_gain, sta.exponent) == (3.0, 1.5, 0.4)
    csmc = make_law(ControllerConfig(csmc_gain=2.0))
    assert isinstance(csmc, Csmc) and csmc.gain == 2.0


@pytest.mark.parametrize("build, message", [
    (lambda: Csmc(-1.0), r"csmc\.gain = -1\.0: must be finite and >= 0"),
    (lambda: Csmc(math.nan), r"csmc\.gain = nan: must be finite and >= 0"),
    (lambda: SuperTwisting(gain=-2.0), r"sta\.gain = -2\.0: must be finite and >= 0"),
    (lambda: SuperTwisting(integral_gain=-1.0),
     r"sta\.integral_gain = -1\.0: must be finite and >= 0"),
    (lambda: SuperTwisting(exponent=0.0),
     r"sta\.exponent = 0\.0: must be finite and > 0 and <= 0\.5"),
    (lambda: SuperTwisting(exponent=0.6),
     r"sta\.exponent = 0\.6: must be finite and > 0 and <= 0\.5"),
    (lambda: SuperTwisting(exponent=-0.1), r"sta\.exponent = -0\.1: must be finite and > 0"),
    (lambda: SuperTwisting(exponent=math.inf), r"sta\.exponent = inf: must be finite"),
    (lambda: SlidingModeController(TABLE_3, Csmc(), surface_slope=0.0),
     r"surface_slope = 0\.0: must be finite and > 0"),
    (lambda: ControllerConfig(csmc_gain=-1.0), r"csmc\.gain = -1\.0: must be finite and >= 0"),
    (lambda: ControllerConfig(sta_gain=-2.0), r"sta\.gain = -2\.0: must be finite and >= 0"),
    (lambda: ControllerConfig(sta_exponent=0.7), r"sta\.exponent = 0\.7: must be finite and > 0"),
    (lambda: ControllerConfig(surface_slope=-1.0),
     r"surface_slope = -1\.0: must be finite and > 0"),
    (lambda: ControllerConfig(law="pid"), r"law = 'pid': must be one of csmc, sta, asta"),
    (lambda: ControllerConfig(model="table3"), r"model = 'table3': must be one of paper, physical"),
    (lambda: ControllerConfig(csmc_gain="1"), r"csmc\.gain = '1': must be a number"),
])
def test_bad_gains_name_the_parameter_the_value_and_the_rule(build, message):
    with pytest.raises(ValueError, match=message):
        build()
