"""The controller: the sliding-mode laws and their parameters (:mod:`~pam_arm_control.law`),
the controller that holds a law (:mod:`~pam_arm_control.controller`), Levant's differentiator
(:mod:`~pam_arm_control.differentiator`), the gains' sufficient conditions
(:mod:`~pam_arm_control.conditions`), and the controller node's rules on its inputs
(:mod:`~pam_arm_control.inputs`, :mod:`~pam_arm_control.inbox`). None of these imports rclpy;
the node (:mod:`pam_arm_control.node`, ``pam-arm-controller``) and its lifecycle are not
imported here.
"""

from pam_arm_control.conditions import asta_conditions, sta_conditions
from pam_arm_control.controller import SlidingModeController, make_controller
from pam_arm_control.differentiator import Differentiator
from pam_arm_control.law import (
    AdaptiveSuperTwisting,
    ControllerConfig,
    Csmc,
    SuperTwisting,
    make_law,
)

__all__ = ["Csmc", "SuperTwisting", "AdaptiveSuperTwisting", "ControllerConfig", "make_law",
           "SlidingModeController", "make_controller", "Differentiator", "sta_conditions",
           "asta_conditions"]
