"""The closed loop offline: :mod:`.scenarios` (what a run is made of, the paper's and the
rig's), :mod:`.simulate` (one run, or a Monte Carlo batch of them), :mod:`.runs` (a run read
back from a bag; the one module here that imports rclpy), :mod:`.metrics` (the figures of merit
of a run). The names a user imports are in :mod:`pam_arm_analysis` itself.
"""

__all__ = ["scenarios", "simulate", "runs", "metrics"]
