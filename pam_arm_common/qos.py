"""QoS profiles as values: policy names as in rmw, durations in ns. No ROS here.

This is the form rosbag2 stores a topic's offered profiles in (:mod:`pam_arm_bag.metadata`
writes and reads its YAML); :mod:`pam_arm_common.ros.qos` converts it to and from rclpy's
``QoSProfile`` for every tool that makes endpoints for topics found at run time.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Qos", "INFINITE"]

#: RMW_DURATION_INFINITE in nanoseconds: {sec: 9223372036, nsec: 854775807}.
INFINITE = 2**63 - 1


@dataclass(frozen=True)
class Qos:
    """One QoS profile (policy names as in rmw's ``qos_string_conversions``, durations in ns).

    ``deadline``, ``lifespan``, ``liveliness_lease_duration`` [ns]; :data:`INFINITE` is
    RMW_DURATION_INFINITE and 0 is "unspecified". A publisher's profile seen through
    discovery has ``history = "unknown"`` and ``depth = 0`` on Fast DDS.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: int = INFINITE
    lifespan: int = INFINITE
    liveliness: str = "automatic"
    liveliness_lease_duration: int = INFINITE
    avoid_ros_namespace_conventions: bool = False
