"""The controller beyond the paper in the offline closed loop: the paper's runs unchanged bit
for bit, bumpless switches between every pair of laws, the windup of the super-twisting
integral with and without the limit, the differentiator in the loop, batch = single runs."""

from __future__ import annotations

import hashlib
import itertools

import numpy as np
import pytest

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.scenarios import PAPER_SCENARIOS, Scenario
from pam_arm_analysis.loop.simulate import simulate, simulate_batch
from pam_arm_sim.model import TABLE_3

RELAY_FLIP = 2.0 * 1.0 / TABLE_3.b  # 2k/b ≈ 103 kPa, the CSMC's own jumps

#: sha256 (first 32 hex digits) of q, q̇, e, s, u_sw, ΔP, τ of each of the paper's four runs
#: (little-endian float64), as the paper's controller computed them before the laws beyond
#: the paper existed. IEEE arithmetic makes them the same on any machine with a correctly
#: rounded libm (glibc's sin/cos/pow on x86-64 and aarch64).
PAPER_DIGESTS = {
    "csmc_sines": "379765e4c00e06f9eba08591774752dc",
    "sta_sines": "d11c21284205cd8f2e729e99e989d990",
    "csmc_steps": "f02dc55474e9d1fa132c8b6c78c793d1",
    "sta_steps": "a030595f04865448f4db882ad8d7aef5",
}


def _digest(run) -> str:
    h = hashlib.sha256()
    for name in ("q", "qdot", "e", "s", "u_sw", "delta_p", "tau"):
        h.update(np.ascontiguousarray(getattr(run, name), dtype="<f8").tobytes())
    return h.hexdigest()[:32]


def test_the_papers_runs_are_the_same_floats_with_every_new_parameter_at_its_default(paper_run):
    defaults = {"csmc.boundary_layer": 0.0, "delta_p_limit": 0.0, "velocity_source": "measured"}
    for scenario in PAPER_SCENARIOS:
        assert _digest(paper_run(scenario.name)) == PAPER_DIGESTS[scenario.name], scenario.name
        assert scenario.with_parameters(controller=defaults) == scenario
    short = Scenario.paper("sta", "steps")
    explicit = short.with_parameters(controller={**defaults, "asta.mu": 0.5,
                                                 "differentiator.lipschitz": 99.0})
    a, b = simulate(short, steps=3000), simulate(explicit, steps=3000)
    for name in ("q", "delta_p", "s", "integral"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_the_paper_batch_is_the_same_floats():
    # Recorded as the golden digests were: two draws (seed 1) of the steps, 3 s, settle 1 s.
    expected = {"csmc": ([0.02524008655494159, 0.02417705793656369],
                         [78623.37392437694, 66485.94532451134]),
                "sta": ([0.026615320030039687, 0.023137991108656372],
                        [63.96549577480035, 75.2796493402398])}
    for law, (rms, tv) in expected.items():
        b = simulate_batch(Scenario.paper(law, "steps"), runs=2, seed=1, steps=3000, settle=1.0)
        assert b.rms_error.tolist() == rms and b.total_variation.tolist() == tv


# -- bumpless switching between every pair of laws --------------------------------------------

#: Each law as controller parameters. The conditioned STA knows a limit of 950 kPa, above the
#: sines' peaks (≈ 925 kPa: at 900 kPa the arm is lost under every law, the task is beyond the
#: actuator): what is tested here is the handover; the conditioning is tested with a held step
#: below.
LAWS = {"csmc": {"law": "csmc"},
        "csmc_phi": {"law": "csmc", "csmc.boundary_layer": 0.01},
        "sta": {"law": "sta"},
        "sta_conditioned": {"law": "sta", "delta_p_limit": 950.0},
        "asta": {"law": "asta"}}
SMOOTH = {"csmc_phi", "sta", "sta_conditioned", "asta"}
STATEFUL = {"sta", "sta_conditioned", "asta"}
SWITCH, STEPS = 15000, 20000  # after 15 s every law slides on the sines


@pytest.fixture(scope="module")
def continuous():
    """Each law run on the sines from the start, for comparison."""
    base = Scenario.paper("csmc", "sines")
    return {n: simulate(base.with_parameters(controller=p), steps=STEPS) for n, p in LAWS.items()}


def _switched(first: str, second: str):
    base = Scenario.paper("csmc", "sines")
    new = base.with_parameters(controller=LAWS[second]).controller

    def on_step(k, controller, plant):
        if k == SWITCH:  # what the node does on a parameter change
            controller.configure(new, set(LAWS[second]) | set(LAWS[first]))

    return simulate(base.with_parameters(controller=LAWS[first]), steps=STEPS, on_step=on_step)


@pytest.mark.parametrize("first, second", list(itertools.permutations(LAWS, 2)))
def test_a_switch_between_any_two_laws_is_bumpless(first, second, continuous):
    run, k = _switched(first, second), SWITCH
    a, b = continuous[first], continuous[second]
    jump = abs(run.delta_p[k] - run.delta_p[k - 1])
    if first in SMOOTH and second in STATEFUL:
        assert jump < 1.0  # kPa: continuous, the new integral takes over the mean
    elif second in STATEFUL:
        assert jump < 0.5 * RELAY_FLIP  # from the relay's last extreme to its mean
    else:
        # Into a law with no state: ΔP moves to what that law gives at this state, at most
        # one relay flip away (a boundary layer hands −k·s/φ ≈ 0 for the STA's ū_sw ≈ −Δf).
        assert jump < RELAY_FLIP
    if second in SMOOTH:  # and continuous from then on, as the new law is on its own
        assert np.max(np.abs(np.diff(run.delta_p[k + 1:]))) < (
            1.5 * np.max(np.abs(np.diff(b.delta_p[k:]))) + 1.0)
    # No transient: s and e stay within the bands the two laws keep on their own, and the
    # switched run ends where the continuous run of the new law is.
    s_band = max(np.max(np.abs(a.s[k - 1000:k])), np.max(np.abs(b.s[k:])))
    assert np.max(np.abs(run.s[k:])) <= 1.1 * s_band
    e_band = max(np.max(np.abs(a.e[k - 5000:k])), np.max(np.abs(b.e[k:])))
    assert np.max(np.abs(run.e[k:])) <= 1.1 * e_band
    assert np.max(np.abs(run.s[-1000:])) <= 1.1 * np.max(np.abs(b.s[-1000:])) + 1e-6
    assert run.law[k - 1] != run.law[k] or LAWS[first]["law"] == LAWS[second]["law"]


def test_switching_to_the_differentiator_mid_run_does_not_bump():
    # The differentiator put in starts from the last measured q̇: ė, s and ΔP go on from
    # where they were (its own error, ~L·τ, then adds a chattering of that size only).
    scenario = Scenario.paper("sta", "sines")
    cfg = scenario.with_parameters(controller={"velocity_source": "differentiator"}).controller

    def on_step(k, controller, plant):
        if k == SWITCH:
            controller.configure(cfg, {"velocity_source"})

    run = simulate(scenario, steps=STEPS, on_step=on_step)
    throughout = simulate(scenario.with_parameters(controller={"velocity_source":
                                                               "differentiator"}), steps=STEPS)
    k = SWITCH
    assert abs(run.e_dot[k] - run.e_dot[k - 1]) < 1e-4
    assert abs(run.delta_p[k] - run.delta_p[k - 1]) < 1.0
    assert np.max(np.abs(run.s[k:])) < 5.0 * cfg.differentiator_lipschitz * 0.001
    assert np.max(np.abs(run.e[k:])) <= 1.1 * np.max(np.abs(throughout.e[k:]))
    # The controller's ė is now the differentiator's, not the measured one.
    assert np.max(np.abs(run.e_dot[k:] - (run.qdot[k:] - run.qdot_d[k:]))) > 1e-4


# -- windup -----------------------------------------------------------------------------------


def _held_step(limit: float, law: str = "sta"):
    """A step from 1.5 to 1.9 rad at 1 s with valves that give 330 kPa: holding 1.9 rad takes
    about −315 kPa on the nominal arm and more on the true one (5 % off), so from 8 s on the
    command stays clipped — the setting in which an integral winds up."""
    scenario = Scenario.paper(law, "steps").with_parameters(
        plant={"delta_p_limit": 330.0, "initial_position": 1.5},
        reference={"steps.times": [0.0, 1.0], "steps.positions": [1.5, 1.9]},
        controller={"delta_p_limit": limit})
    return simulate(scenario, steps=10_000)


@pytest.mark.parametrize("law", ["sta", "asta"])
def test_the_free_integral_winds_up_while_saturated_and_the_conditioned_does_not(law):
    free, conditioned = _held_step(0.0, law), _held_step(330.0, law)
    for run in (free, conditioned):
        saturated = np.abs(run.applied) >= 330.0
        assert np.all(saturated[9000:]) and not np.any(saturated[2000:7000])
    # Free: z keeps integrating at −W (or −β/2) through the last second, past anything it
    # needed before; conditioned: it stays within the range it had before the saturation.
    before = np.max(np.abs(conditioned.integral[:7000]))
    assert free.integral[-1] - free.integral[9000] < -0.4
    assert np.max(np.abs(free.integral)) > 2.0 * before
    assert np.max(np.abs(conditioned.integral)) <= before + 1e-9


def test_a_batch_reads_the_windup_as_the_single_run_does():
    scenario = Scenario.paper("sta", "steps").with_parameters(controller={"delta_p_limit": 600.0})
    run = simulate(scenario, steps=4000)
    batch = simulate_batch(scenario, factors=np.full((8, 1), 1.05), steps=4000, settle=1.0)
    assert batch.peak_integral[0] == pytest.approx(np.max(np.abs(run.integral)), rel=1e-12)


# -- batch = single runs ----------------------------------------------------------------------

BATCH_FIELDS = ("rms_error", "max_error", "total_variation", "peak_delta_p", "over_p0",
                "peak_integral")


@pytest.mark.parametrize("controller", [
    {"law": "asta"},
    {"law": "csmc", "csmc.boundary_layer": 0.01},
    {"law": "sta", "delta_p_limit": 600.0},
    {"law": "asta", "delta_p_limit": 600.0},
    {"law": "sta", "velocity_source": "differentiator"},
    {"law": "asta", "velocity_source": "differentiator", "delta_p_limit": 600.0},
], ids=lambda c: "-".join(f"{v}" for v in c.values()))
def test_batch_reproduces_simulate_for_the_new_laws(controller):
    scenario = Scenario.paper("csmc", "steps").with_parameters(
        reference={"steps.times": [0.0, 2.0]}, controller=controller)
    uncertainties = (0.05, -0.03)
    factors = np.array([[1.0 + u for u in uncertainties]] * 8)
    batch = simulate_batch(scenario, factors=factors, steps=5000, settle=2.0)
    for j, u in enumerate(uncertainties):
        run = simulate(scenario.with_parameters(plant={"uncertainty": u}), steps=5000)
        single = metrics.compute(run, settle=2.0)
        for name in BATCH_FIELDS[:-1]:
            assert getattr(batch, name)[j] == pytest.approx(getattr(single, name), rel=1e-12), name
        assert batch.peak_integral[j] == pytest.approx(np.max(np.abs(run.integral)), rel=1e-12)
