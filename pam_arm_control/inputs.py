"""States and references from messages of any layout (hand-made ones, naming more joints or
leaving velocities out): the values the controller takes, or why it cannot take them.

The loop's own one-joint layout takes the fast path (``pam_arm_common.wire``); these are the
decoded ``sensor_msgs/JointState`` and ``trajectory_msgs/JointTrajectory`` of everything else.
No ROS here: a message is anything with those fields.
"""

from __future__ import annotations

from typing import NamedTuple

from pam_arm_common.names import JOINT
from pam_arm_common.simtime import stamp_to_ns

__all__ = ["Refused", "state_values", "reference_values"]


class Refused(NamedTuple):
    """Why a message cannot be used: ``kind`` of fault (said at most once a second each) and
    ``what``, in words.
    """

    kind: str
    what: str


def state_values(msg) -> tuple[int, float, float] | Refused:
    """(t [ns], q [rad], q̇ [rad/s]) of joint ``elbow`` from a JointState."""
    try:
        i = msg.name.index(JOINT)
    except ValueError:
        return Refused("state joint", f"joint_states without joint '{JOINT}' "
                       f"(names {list(msg.name)})")
    if len(msg.position) <= i or len(msg.velocity) <= i:
        return Refused("state arrays", "joint_states with position or velocity missing for "
                       f"'{JOINT}' ({len(msg.position)} positions, {len(msg.velocity)} "
                       "velocities)")
    return stamp_to_ns(msg.header.stamp), msg.position[i], msg.velocity[i]


def reference_values(msg) -> tuple[int, tuple[float, float, float]] | Refused:
    """(t [ns], (q_d, q̇_d, q̈_d)) of joint ``elbow`` from a JointTrajectory's first point;
    velocities and accelerations left out by a hand-made reference are taken as 0.
    """
    try:
        j = list(msg.joint_names).index(JOINT)
    except ValueError:
        return Refused("reference joint", f"reference without joint '{JOINT}' "
                       f"(joint_names {list(msg.joint_names)})")
    if not msg.points:
        return Refused("reference points", "reference with no points")
    point = msg.points[0]
    if len(point.positions) <= j:
        return Refused("reference arrays", f"reference with no position for '{JOINT}'")
    values = (point.positions[j],
              point.velocities[j] if len(point.velocities) > j else 0.0,
              point.accelerations[j] if len(point.accelerations) > j else 0.0)
    return stamp_to_ns(msg.header.stamp), values
