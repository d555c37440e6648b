"""The scenarios a run is made of, and the ones the project runs: the paper's four and the
rig beyond the paper. No ROS here.

A :class:`Scenario` is the three nodes' parameters, as config values that check themselves;
:data:`PAPER_SCENARIOS` are the runs of the paper's section 4, and :data:`RIG_LEVELS` with
:data:`RIG_CONTROLLER` the rig beyond it in four levels, as parameters added to a scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pam_arm_analysis.loop.metrics import P0
from pam_arm_common.names import (
    CONTROLLER_NODE,
    PAPER_LAWS,
    PLANT_NODE,
    PROFILES,
    REFERENCE_NODE,
    run_name,
)
from pam_arm_common.schema import from_parameters, to_parameters
from pam_arm_control.law import ControllerConfig
from pam_arm_reference.trajectories import ReferenceConfig
from pam_arm_sim.plant import PlantConfig

__all__ = ["Scenario", "PAPER_SCENARIOS", "PAPER_DURATIONS", "NODE_CONFIGS", "RIG_LEVELS",
           "RIG_CONTROLLER"]

#: The graph's nodes (default names), each with the config value that checks its parameters.
NODE_CONFIGS = {PLANT_NODE: PlantConfig, REFERENCE_NODE: ReferenceConfig,
                CONTROLLER_NODE: ControllerConfig}
#: Length of the paper's runs [s] (section 4), by reference profile.
PAPER_DURATIONS = {"sines": 100.0, "steps": 60.0}


@dataclass(frozen=True)
class Scenario:
    """Everything a run depends on: the three nodes' parameters."""

    plant: PlantConfig = PlantConfig(mode="lockstep")
    reference: ReferenceConfig = ReferenceConfig()
    controller: ControllerConfig = ControllerConfig()

    @classmethod
    def paper(cls, law: str, profile: str, **plant: object) -> Scenario:
        """One of the paper's four runs (section 4): q0 = 1 rad, 5 % uncertainty, dt = 1 ms,
        sines for 100 s or steps for 60 s.
        """
        return cls(
            plant=PlantConfig(mode="lockstep", duration=PAPER_DURATIONS[profile], **plant),
            reference=ReferenceConfig(profile=profile),
            controller=ControllerConfig(law=law),
        )

    def with_parameters(self, plant: dict | None = None, reference: dict | None = None,
                        controller: dict | None = None) -> Scenario:
        """A copy with some ROS-named parameters changed, e.g. ``{"sta.gain": 3.0}``."""
        return Scenario(
            from_parameters(PlantConfig, plant or {}, self.plant),
            from_parameters(ReferenceConfig, reference or {}, self.reference),
            from_parameters(ControllerConfig, controller or {}, self.controller),
        )

    def configs(self) -> dict:
        """Node name → its config value, in the order of :data:`NODE_CONFIGS`."""
        values = (self.plant, self.reference, self.controller)
        return {node: next(v for v in values if isinstance(v, cls))
                for node, cls in NODE_CONFIGS.items()}

    def parameters(self) -> dict:
        """Node name → ROS-named parameters, as the nodes would declare them; empty arrays
        are left out (ROS cannot type them, and they are the defaults).
        """
        return {node: {k: v for k, v in to_parameters(c).items() if v != ()}
                for node, c in self.configs().items()}

    @property
    def name(self) -> str:
        return run_name(self.controller.law, self.reference.profile)


PAPER_SCENARIOS = tuple(Scenario.paper(law, profile)
                        for profile in PROFILES for law in PAPER_LAWS)

#: The rig beyond the paper in four levels, each the plant parameters added to a scenario:
#: the paper's ideal actuator and sensors; valves that saturate at |ΔP| = P0 = 400 kPa (each
#: muscle then stays within 0 … 800 kPa); that and a pressure lag of τ = 20 ms; all of that
#: and a 12-bit encoder (2π/4096 rad) with noise of 1e-4 rad on q and 0.01 rad/s on q̇.
RIG_LEVELS = {
    "ideal": {},
    "limit": {"delta_p_limit": P0},
    "lag": {"delta_p_limit": P0, "pressure_time_constant": 0.02},
    "sensors": {"delta_p_limit": P0, "pressure_time_constant": 0.02,
                "position_resolution": 2 * math.pi / 4096, "position_noise": 1e-4,
                "velocity_noise": 0.01},
}

#: The controller that knows the rig of each level (controller parameters beside
#: :data:`RIG_LEVELS`): from the limit on it clips at the valves' P0 = 400 kPa with its integral
#: conditioned; with the sensors it takes q̇ from the differentiator of the encoder's q, with
#: L = 2 rad/s² (the rig study's scan: the smallest L that keeps the STA and the ASTA on its
#: feasible scenarios, whose steps need more than the sines' 0.05 rad/s²).
RIG_CONTROLLER = {
    "ideal": {},
    "limit": {"delta_p_limit": P0},
    "lag": {"delta_p_limit": P0},
    "sensors": {"delta_p_limit": P0, "velocity_source": "differentiator",
                "differentiator.lipschitz": 2.0},
}
