"""The reference: the trajectories (:mod:`~pam_arm_reference.trajectories`: eq. 32's sines,
steps) and their parameters, without rclpy; the node (:mod:`pam_arm_reference.node`,
``pam-arm-reference``) is not imported here.
"""

from pam_arm_reference.trajectories import ReferenceConfig, Sines, Steps, make_reference

__all__ = ["ReferenceConfig", "Sines", "Steps", "make_reference"]
