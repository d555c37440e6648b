"""The laws beyond the paper (pam_arm_control.law, .controller): the CSMC's boundary layer,
the actuator limit the controller knows with the conditioned super-twisting integral, the
adaptive-gain super-twisting, each against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pam_arm_control.controller import SlidingModeController, make_controller
from pam_arm_control.differentiator import Differentiator
from pam_arm_control.law import (
    AdaptiveSuperTwisting,
    ControllerConfig,
    Csmc,
    SuperTwisting,
    make_law,
)
from pam_arm_sim.model import TABLE_3, BatchModel

B = 0.019355  # Table 3 [rad/s² per kPa]
#: As in test_law.py: at q = 1.2, q̇ = 0.3 against q_d = 1, q̇_d = 0.1, q̈_d = −0.2, e = ė = 0.2,
#: s = 0.4 (λ = 1) and u_eq = −f0 + q̈_d − λė.
STATE = dict(q=1.2, qdot=0.3, q_d=1.0, qdot_d=0.1, qddot_d=-0.2)
U_EQ = 6.5097786240299


def update(controller, dt=0.001, **overrides):
    x = {**STATE, **overrides}
    return controller.update(x["q"], x["qdot"], x["q_d"], x["qdot_d"], x["qddot_d"], dt)


# -- the boundary layer -----------------------------------------------------------------------


def test_boundary_layer_by_hand():
    law = Csmc(2.0, boundary_layer=0.5)
    # −k sat(s/φ): inside the layer linear, outside the relay's ±k.
    assert law.switching(0.4, 0.001) == pytest.approx(-2.0 * 0.8, rel=1e-15)
    assert law.switching(-0.1, 0.001) == pytest.approx(0.4, rel=1e-15)
    assert law.switching(1.0, 0.001) == -2.0 and law.switching(-7.0, 0.001) == 2.0
    np.testing.assert_allclose(law.switching(np.array([0.25, -3.0, 0.0]), 0.001), [-1.0, 2.0, 0.0])
    controller = SlidingModeController(TABLE_3, Csmc(1.0, boundary_layer=0.5), 1.0)
    *_, u_sw, dp = update(controller)
    assert u_sw == pytest.approx(-0.8, rel=1e-15)
    assert dp == pytest.approx((U_EQ - 0.8) / B, rel=1e-12)


def test_a_zero_boundary_layer_is_the_relay():
    relay, layer = Csmc(1.0), Csmc(1.0, boundary_layer=0.0)
    for s in (0.3, -1e-12, 0.0):
        assert layer.switching(s, 0.001) == relay.switching(s, 0.001)


# -- the limit the controller knows -----------------------------------------------------------


def test_the_controller_clips_its_command_at_the_limit():
    # Unclipped ΔP = (u_eq − 1)/b = 284.67 kPa (test_law.py's CSMC by hand).
    free = update(SlidingModeController(TABLE_3, Csmc(1.0), 1.0))
    assert free[5] == pytest.approx(284.6695233288504, rel=1e-12)
    clipped = update(SlidingModeController(TABLE_3, Csmc(1.0), 1.0, limit=200.0))
    assert clipped[5] == 200.0
    assert clipped[:5] == free[:5]  # u_sw is what the law asked for
    low = update(SlidingModeController(TABLE_3, Csmc(1.0), 1.0, limit=200.0), qddot_d=-20.0)
    assert low[5] == -200.0
    roomy = update(SlidingModeController(TABLE_3, Csmc(1.0), 1.0, limit=300.0))
    assert roomy == free  # a limit that does not bind changes nothing


def test_the_conditioned_integral_moves_toward_what_the_actuator_can_realize():
    # q̈_d = −20: u_eq = 6.9097786240299 − 20 − 0.2 = −13.2902213759701, s = 0.4 > 0 still;
    # the STA asks u_sw = −2√0.4 = −1.26491, ΔP = −752.0 kPa, clipped to −200. The realizable
    # switching term is −200·b − u_eq = 9.41922137597; z − it < 0, so the conditioned z
    # rises by W·dt where the unconditioned one (sign s = +1) falls by W·dt.
    u_eq = -13.2902213759701
    conditioned = SlidingModeController(TABLE_3, SuperTwisting(2.0, 1.0, 0.5), 1.0, limit=200.0)
    free = SlidingModeController(TABLE_3, SuperTwisting(2.0, 1.0, 0.5), 1.0)
    for c in (conditioned, free):
        _, _, s, ueq, u_sw, dp = update(c, dt=0.0, qddot_d=-20.0)
        assert (s, ueq) == (pytest.approx(0.4), pytest.approx(u_eq, rel=1e-12))
        assert u_sw == pytest.approx(-2.0 * math.sqrt(0.4), rel=1e-14)
    assert (u_eq - 2.0 * math.sqrt(0.4)) / B == pytest.approx(-752.0, abs=0.1)
    update(conditioned, dt=0.01, qddot_d=-20.0)
    update(free, dt=0.01, qddot_d=-20.0)
    assert conditioned.law.integral == pytest.approx(+0.01, abs=1e-15)
    assert free.law.integral == pytest.approx(-0.01, abs=1e-15)


def test_the_conditioned_integral_stays_bounded_while_saturated_and_the_free_one_winds_up():
    # 12 s held at a state whose command stays beyond the limit: the paper's STA integrates
    # −W sign(s) all along (−12 after 12 s at W = 1), the conditioned one rises at W to the
    # realizable switching term, 9.42, by 9.42 s and chatters there by W·dt.
    dt, n = 0.001, 12_000
    realizable = -200.0 * B - (-13.2902213759701)
    results = {}
    for limit in (0.0, 200.0):
        c = SlidingModeController(TABLE_3, SuperTwisting(2.0, 1.0, 0.5), 1.0, limit=limit)
        z = [update(c, dt=dt if k else 0.0, qddot_d=-20.0) and c.law.integral for k in range(n)]
        results[limit] = np.array(z)
    assert results[0.0][-1] == pytest.approx(-(n - 1) * dt, rel=1e-9)  # the windup, by hand
    held = results[200.0][-1000:]
    assert np.max(np.abs(held - realizable)) <= 1.0 * dt + 1e-12
    assert np.max(np.abs(results[200.0])) <= abs(realizable) + dt


def test_a_csmc_has_nothing_to_condition():
    c = SlidingModeController(TABLE_3, Csmc(1.0), 1.0, limit=10.0)
    update(c)
    assert c.law.integral == 0.0


def test_clipping_and_conditioning_on_arrays_equal_floats():
    q, qdd = np.array([1.2, 1.2, 0.9]), np.array([-20.0, -0.2, 3.0])
    for law in (lambda: SuperTwisting(2.0, 1.0, 0.5), lambda: AdaptiveSuperTwisting(),
                lambda: Csmc(1.0, 0.05)):
        batch = SlidingModeController(BatchModel(TABLE_3, np.ones((8, 1))), law(), 1.0,
                                      limit=250.0)
        singles = [SlidingModeController(TABLE_3, law(), 1.0, limit=250.0) for _ in q]
        for step in range(4):
            out = batch.update(q, 0.3, 1.0, 0.1, qdd, 0.001 if step else 0.0)
            for j, c in enumerate(singles):
                one = c.update(float(q[j]), 0.3, 1.0, 0.1, float(qdd[j]), 0.001 if step else 0.0)
                np.testing.assert_allclose([np.broadcast_to(x, 3)[j] for x in out], one,
                                           rtol=1e-13, atol=1e-15)
                assert np.broadcast_to(batch.law.integral, 3)[j] == pytest.approx(
                    c.law.integral, abs=1e-15)


# -- the adaptive-gain super-twisting ---------------------------------------------------------


def test_asta_defaults_start_at_the_papers_sta():
    law = AdaptiveSuperTwisting()
    # α(0) = 2 = λ of eq. 29 and β(0)/2 = (2·0.25·2 + 0.75 + 4·0.25²)/2 = 1 = W.
    assert law.gain == 2.0 and law.beta(law.gain) / 2.0 == 1.0
    assert law.rate == 2.0 * math.sqrt(2.0 / 2.0)
    sta = SuperTwisting(2.0, 1.0, 0.5)
    assert law.switching(0.3, 0.0) == sta.switching(0.3, 0.0)


def test_asta_by_hand():
    law = AdaptiveSuperTwisting(initial_gain=2.0, omega=2.0, gamma=2.0, mu=0.01, min_gain=0.05,
                                eta=0.1, epsilon=0.25, lam=0.75)
    # β(α) = 0.5 α + 1, rate ω1√(γ1/2) = 2.
    # 1: s = 0.25 > μ: α = 2, z = 0, u = −2·0.5 = −1; α will grow at 2.
    assert law.switching(0.25, 0.01) == pytest.approx(-1.0, abs=1e-15)
    # 2: z = 0 − (β/2)·sign(s)·dt = −0.01, α = 2 + 2·0.01 = 2.02, β = 2.01;
    #    s = 0.0025 < μ: u = −2.02·0.05 − 0.01 = −0.111; α will shrink at 2.
    assert law.switching(0.0025, 0.01) == pytest.approx(-0.111, abs=1e-14)
    assert (law.gain, law.integral) == (pytest.approx(2.02, abs=1e-15), pytest.approx(-0.01))
    # 3 (dt = 0.02): z = −0.01 − 1.005·0.02 = −0.0301, α = 2.02 − 0.04 = 1.98;
    #    s = −0.04: u = +1.98·0.2 − 0.0301 = 0.3659.
    assert law.switching(-0.04, 0.02) == pytest.approx(0.3659, abs=1e-14)
    assert law.integral == pytest.approx(-0.0301, abs=1e-15)


def test_asta_gain_below_its_floor_grows_at_eta():
    law = AdaptiveSuperTwisting(initial_gain=0.06, min_gain=0.05, eta=0.1, mu=0.01)
    law.switching(0.001, 0.0)  # |s| < μ: α will shrink at 2
    law.switching(0.001, 0.01)  # α = 0.06 − 0.02 = 0.04 ≤ α_m: from here η
    assert law.gain == pytest.approx(0.04, abs=1e-15)
    law.switching(0.001, 0.01)
    assert law.gain == pytest.approx(0.041, abs=1e-15)


def test_asta_gain_does_not_grow_while_saturated():
    free = SlidingModeController(TABLE_3, AdaptiveSuperTwisting(), 1.0)
    held = SlidingModeController(TABLE_3, AdaptiveSuperTwisting(), 1.0, limit=200.0)
    for k in range(100):  # s = 0.4 > μ throughout: α grows at 2 unless saturated
        update(free, dt=0.01 if k else 0.0)
        update(held, dt=0.01 if k else 0.0)
    assert free.law.gain == pytest.approx(2.0 + 99 * 0.02, rel=1e-12)
    assert held.law.gain == 2.0


# -- configuration ----------------------------------------------------------------------------


def test_config_builds_every_new_law_and_part():
    cfg = ControllerConfig(law="asta", asta_initial_gain=3.0, asta_mu=0.02, csmc_boundary_layer=0.1,
                           delta_p_limit=400.0, velocity_source="differentiator",
                           differentiator_lipschitz=7.0)
    c = make_controller(cfg, TABLE_3)
    assert isinstance(c.law, AdaptiveSuperTwisting) and c.law.gain == 3.0 and c.law.mu == 0.02
    assert c.limit == 400.0
    assert isinstance(c.differentiator, Differentiator) and c.differentiator.lipschitz == 7.0
    csmc = make_law(ControllerConfig(csmc_boundary_layer=0.1))
    assert csmc.boundary_layer == 0.1
    default = make_controller(ControllerConfig(), TABLE_3)
    assert (default.limit, default.differentiator, default.law.boundary_layer) == (0.0, None, 0.0)


@pytest.mark.parametrize("build, message", [
    (lambda: ControllerConfig(law="pid"), r"law = 'pid': must be one of csmc, sta, asta"),
    (lambda: ControllerConfig(csmc_boundary_layer=-0.1), r"csmc\.boundary_layer = -0\.1"),
    (lambda: ControllerConfig(delta_p_limit=-1.0), r"delta_p_limit = -1\.0: must be finite"),
    (lambda: ControllerConfig(velocity_source="encoder"),
     r"velocity_source = 'encoder': must be one of measured, differentiator"),
    (lambda: ControllerConfig(differentiator_lipschitz=0.0),
     r"differentiator\.lipschitz = 0\.0: must be finite and > 0"),
    (lambda: ControllerConfig(asta_mu=0.0), r"asta\.mu = 0\.0: must be finite and > 0"),
    (lambda: AdaptiveSuperTwisting(min_gain=-1.0), r"asta\.min_gain = -1\.0"),
    (lambda: Csmc(1.0, boundary_layer=math.inf), r"csmc\.boundary_layer = inf"),
    (lambda: SlidingModeController(TABLE_3, Csmc(), 1.0, limit=math.nan), r"delta_p_limit = nan"),
])
def test_bad_new_parameters_name_the_parameter_the_value_and_the_rule(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_asta_conditions_by_hand_and_a_warning_for_mu_below_the_accuracy_of_s():
    import warnings

    from pam_arm_control.conditions import asta_conditions

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = asta_conditions(AdaptiveSuperTwisting(), lipschitz=5.0)
    # The differentiator's error on q̇ with L = 5 at dt = 1 ms: 1.5·5·0.001 = 0.0075 < μ = 0.01.
    assert ok.satisfied and ok.mu_floor == pytest.approx(0.0075, rel=1e-12)
    # Eq. 30 with λ = α and W = β(α)/2 = (0.5α + 1)/2: at α = 2.729, W = 1.18225 and
    # 4·0.5·1.1·(W + 0.5)/(0.9³(W − 0.5)) = 7.4412 ≤ α² = 7.4474; at α = 2.728 the bound is
    # 7.4428 > α² = 7.4420: the least α on the grid of 0.001 is 2.729.
    assert ok.alpha_eq30 == pytest.approx(2.729, abs=1e-9)
    with pytest.warns(UserWarning, match=r"μ = 0\.003 <= the accuracy of s 0\.0075"):
        bad = asta_conditions(AdaptiveSuperTwisting(mu=0.003), lipschitz=5.0)
    assert not bad.mu_ok
    with pytest.warns(UserWarning, match=r"α\(0\) = 0\.05 <= α_m = 0\.05"):
        asta_conditions(AdaptiveSuperTwisting(initial_gain=0.05, min_gain=0.05))
    assert asta_conditions(AdaptiveSuperTwisting(mu=0.003), warn=False).mu_ok  # measured q̇
