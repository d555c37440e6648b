"""QoS as rclpy's ``QoSProfile``: the loop topics' profile, conversions to and from
:class:`pam_arm_common.qos.Qos` (the form rosbag2 stores), and rosbag2's rules for adapting a
profile to a topic's publishers (or to the publishers a bag recorded).

The recorder and the replay (:mod:`pam_arm_bag`) and the live bridge make endpoints for topics
known only at run time with these; none of it is about bags, so the bag files and the YAML stay
free of ROS.
"""

from __future__ import annotations

from collections.abc import Sequence

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from pam_arm_common.qos import INFINITE, Qos

__all__ = ["LOOP_QOS", "qos_from_profile", "adapt_request_to_offers",
           "adapt_offer_to_recorded_offers"]

#: The 1 kHz loop topics (joint_states, reference, delta_p, controller_state, /clock):
#: reliable, so lockstep never loses a step, and deep enough (1 s at 1 kHz) that a recorder
#: or a plot lagging for a moment loses nothing either: a reliable writer keeps only its
#: last ``depth`` samples for a reader that has not acknowledged them (0.1 s was seen to lose
#: states on a loaded 2-core machine).
LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: rmw_qos_profile_default's depth, which rosbag2 uses for the history it chooses.
DEFAULT_DEPTH = 10


def _name(policy) -> str:
    return policy.name.lower()


def _ns(duration: Duration) -> int:
    return min(int(duration.nanoseconds), INFINITE)


def qos_from_profile(profile: QoSProfile) -> Qos:
    """A profile (e.g. a publisher's, from ``get_publishers_info_by_topic``) as rosbag2
    stores it.
    """
    return Qos(
        history=_name(profile.history),
        depth=int(profile.depth),
        reliability=_name(profile.reliability),
        durability=_name(profile.durability),
        deadline=_ns(profile.deadline),
        lifespan=_ns(profile.lifespan),
        liveliness=_name(profile.liveliness),
        liveliness_lease_duration=_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def _enum(cls, name: str, fallback):
    try:
        value = cls[name.upper()]
    except KeyError:
        return fallback
    return fallback if value.name == "UNKNOWN" else value


def profile_from_qos(qos: Qos, depth: int = DEFAULT_DEPTH) -> QoSProfile:
    """A profile to create an endpoint with; an ``unknown`` history (what discovery reports)
    becomes KEEP_LAST(``depth``), other unknown policies the system default.
    """
    history = _enum(HistoryPolicy, qos.history, HistoryPolicy.KEEP_LAST)
    if history == HistoryPolicy.SYSTEM_DEFAULT:
        history = HistoryPolicy.KEEP_LAST
    return QoSProfile(
        history=history,
        depth=qos.depth if qos.depth > 0 else depth,
        reliability=_enum(ReliabilityPolicy, qos.reliability, ReliabilityPolicy.SYSTEM_DEFAULT),
        durability=_enum(DurabilityPolicy, qos.durability, DurabilityPolicy.SYSTEM_DEFAULT),
        deadline=Duration(nanoseconds=qos.deadline),
        lifespan=Duration(nanoseconds=qos.lifespan),
        liveliness=_enum(LivelinessPolicy, qos.liveliness, LivelinessPolicy.SYSTEM_DEFAULT),
        liveliness_lease_duration=Duration(nanoseconds=qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def adapt_request_to_offers(offers: Sequence[Qos], depth: int) -> QoSProfile:
    """The subscription profile rosbag2 chooses for a set of publishers
    (``Rosbag2QoS::adapt_request_to_offers``): reliable only if every publisher is, transient
    local only if every publisher is (so that one subscription matches them all); deadline,
    lifespan and liveliness left unspecified. History KEEP_LAST(``depth``): rosbag2 keeps 10,
    a recorder at 1 kHz wants more slack.
    """
    profile = QoSProfile(depth=depth)
    if offers and all(q.reliability == "reliable" for q in offers):
        profile.reliability = ReliabilityPolicy.RELIABLE
    elif offers:
        profile.reliability = ReliabilityPolicy.BEST_EFFORT
    else:
        profile.reliability = ReliabilityPolicy.RELIABLE  # rosbag2's default request
    if offers and all(q.durability == "transient_local" for q in offers):
        profile.durability = DurabilityPolicy.TRANSIENT_LOCAL
    else:
        profile.durability = DurabilityPolicy.VOLATILE
    return profile


def _compatible_part(q: Qos) -> tuple:
    return (q.reliability, q.durability, q.deadline, q.liveliness, q.liveliness_lease_duration)


def adapt_offer_to_recorded_offers(offers: Sequence[Qos]) -> QoSProfile:
    """The publisher profile rosbag2 plays a topic with
    (``Rosbag2QoS::adapt_offer_to_recorded_offers``): the recorded profile with the default
    history if all recorded publishers agree on the policies that matter for matching,
    otherwise rosbag2's default (reliable, volatile, KEEP_LAST(10)).
    """
    if offers and all(_compatible_part(q) == _compatible_part(offers[0]) for q in offers):
        profile = profile_from_qos(offers[0])
        profile.history = HistoryPolicy.KEEP_LAST
        profile.depth = DEFAULT_DEPTH
        return profile
    return QoSProfile(depth=DEFAULT_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
