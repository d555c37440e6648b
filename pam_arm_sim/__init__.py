"""The arm: its equations (:mod:`~pam_arm_sim.model`, eq. 1-15, Tables 1-3), its sensors
(:mod:`~pam_arm_sim.sensors`), the plant as a stepping object (:mod:`~pam_arm_sim.plant`), and
the plant node's rules (:mod:`~pam_arm_sim.sender_gate`, :mod:`~pam_arm_sim.pacer`,
:mod:`~pam_arm_sim.loop_statistics`). None of these imports rclpy; the node that wires them,
:mod:`pam_arm_sim.node` (``pam-arm-sim``), is not imported here.

>>> from pam_arm_sim import Plant, PlantConfig
>>> plant = Plant.from_config(PlantConfig(uncertainty=0.0))
"""

from pam_arm_sim.model import PRESETS, TABLE_1, TABLE_2, TABLE_3, Model, preset
from pam_arm_sim.plant import BatchPlant, Plant, PlantConfig, StateOutOfRange

__all__ = ["Model", "preset", "PRESETS", "TABLE_1", "TABLE_2", "TABLE_3", "Plant", "BatchPlant",
           "PlantConfig", "StateOutOfRange"]
