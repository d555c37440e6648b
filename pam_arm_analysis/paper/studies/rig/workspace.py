"""The rig's feasible workspace: where valves that stop at a limit can hold the arm against
gravity, and the scenarios that stay there. No ROS here.

Holding the arm still at q takes ΔP = −f(q, 0)/b (eq. 14), about 981·cos q kPa with Table 3;
the paper's start q0 = 1 rad alone needs 530 kPa, more than P0. The *feasible* scenarios
start at rest at π/2, where nothing is needed, and stay inside the P0 band.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from pam_arm_analysis.loop.metrics import P0
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_common.names import PROFILES
from pam_arm_reference.trajectories import ReferenceConfig, make_reference
from pam_arm_sim.model import Model, preset

__all__ = ["LIMITS", "holding_pressure", "feasible_band", "feasible_scenario",
           "reference_ranges"]

#: Valve limits of the feasible workspace [kPa]: P0 (each muscle within 0 … 2·P0) and more.
LIMITS = (P0, 1.5 * P0)
#: The feasible sines: eq. 32 about π/2 with this amplitude [rad] (peak ≈ 0.26 rad).
FEASIBLE_AMPLITUDE = 0.1
#: The feasible steps: levels [rad] (69° then 112°) from 0 and 20 s, near the 400 kPa
#: band's edges, so that reaching them saturates the valves for a while.
FEASIBLE_STEPS = (1.2, 1.95)


def holding_pressure(q, model: Model) -> float:
    """The ΔP [kPa] that holds the arm still at q: f(q, 0) + b·ΔP = 0 (eq. 14)."""
    return -model.f(q, 0.0) / model.b


def feasible_band(limit: float, model: str = "paper", uncertainty: float = 0.05) -> tuple:
    """The interval (q_low, q_high) [rad] around the arm's hanging-free pose where the arm can
    be held still with |ΔP| ≤ ``limit``, for every plant within ±``uncertainty`` of the
    nominal (all δ scaled alike; the holding pressure is then scaled with them).

    Found by bisection to 1e-12 rad on each side of the pose where the holding pressure is 0.
    """
    nominal = preset(model)
    plants = (nominal.perturbed(-uncertainty), nominal, nominal.perturbed(uncertainty))

    def needed(q: float) -> float:
        return max(abs(holding_pressure(q, m)) for m in plants)

    if not limit > 0.0:
        raise ValueError(f"limit = {limit!r}: must be > 0 kPa")
    centre = _bisect(lambda q: holding_pressure(q, nominal), 0.0, math.pi)
    if needed(centre) > limit:  # every δ scaled alike keeps the centre; other models may not
        raise ValueError(f"limit = {limit} kPa cannot hold the arm anywhere")
    low = _bisect(lambda q: needed(q) - limit, 0.0, centre)
    high = _bisect(lambda q: needed(q) - limit, math.pi, centre)
    return low, high


def _bisect(g, outside: float, inside: float, tol: float = 1e-12) -> float:
    """The root of ``g`` between ``outside`` (g > 0 or of the other sign) and ``inside``."""
    a, b = outside, inside
    ga = g(a)
    while abs(b - a) > tol:
        m = 0.5 * (a + b)
        gm = g(m)
        if (gm > 0) == (ga > 0):
            a, ga = m, gm
        else:
            b = m
    return 0.5 * (a + b)


def feasible_scenario(profile: str, law: str = "csmc") -> Scenario:
    """A scenario that stays inside the 400 kPa band: the arm starts at rest at π/2 (the
    paper's q0 = 1 rad needs 530 kPa just to be held), the sines of eq. 32 with amplitude
    :data:`FEASIBLE_AMPLITUDE`, or steps between :data:`FEASIBLE_STEPS`.
    """
    paper = Scenario.paper(law, profile)
    plant = replace(paper.plant, initial_position=math.pi / 2)
    if profile == "sines":
        reference = ReferenceConfig(profile="sines", sines_amplitude=FEASIBLE_AMPLITUDE)
    else:
        reference = ReferenceConfig(profile="steps", steps_positions=FEASIBLE_STEPS)
    return Scenario(plant, reference, paper.controller)


def reference_range(scenario: Scenario, samples: int = 20001) -> tuple[float, float]:
    """The smallest and largest q_d of a scenario's reference [rad]."""
    reference = make_reference(scenario.reference)
    t = np.linspace(0.0, scenario.plant.duration, samples)
    q = [reference(x)[0] for x in t]
    return min(q), max(q)


def reference_ranges() -> dict[str, tuple[float, float]]:
    """The references' ranges, the arm's start included."""
    out = {}
    for family, make in (("paper", lambda p: Scenario.paper("csmc", p)),
                         ("feasible", feasible_scenario)):
        for profile in PROFILES:
            sc = make(profile)
            low, high = reference_range(sc)
            q0 = sc.plant.initial_position
            out[f"{family} {profile}"] = (min(low, q0), max(high, q0))
    return out
