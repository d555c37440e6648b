"""The markers' geometry (:mod:`pam_arm_live.markers`) as ``visualization_msgs`` messages."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from pam_arm_common.names import FRAME, JOINT
from pam_arm_live.markers import Part, arm_parts

__all__ = ["marker_array", "arm_markers"]

_TYPES = {"cylinder": Marker.CYLINDER, "lines": Marker.LINE_LIST}


def _marker(part: Part, stamp: Time) -> Marker:
    m = Marker()
    m.header.frame_id = FRAME
    m.header.stamp = stamp
    m.ns = part.name
    m.id = part.id
    m.type = _TYPES[part.kind]
    m.action = Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = part.position
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = part.orientation
    m.scale.x, m.scale.y, m.scale.z = part.scale
    m.color.r, m.color.g, m.color.b, m.color.a = part.colour
    m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in part.points]
    m.frame_locked = True
    return m


def marker_array(parts: list[Part], stamp: Time) -> MarkerArray:
    """One marker per part, all in frame ``base``, stamped ``stamp``."""
    return MarkerArray(markers=[_marker(p, stamp) for p in parts])


def arm_markers(state: bytes | None, reference: bytes | None,
                command: bytes | None) -> MarkerArray | None:
    """The arm drawn from the newest ``joint_states``, ``reference`` and ``delta_p`` as
    serialized (CDR; None = none yet), stamped with the state's stamp: q from the state, the
    ghost at q_d when a reference names the joint, ΔP = 0 before a command. None without a
    state naming the joint.
    """
    if state is None:
        return None
    js = deserialize_message(state, JointState)
    if JOINT not in js.name:
        return None
    q = js.position[list(js.name).index(JOINT)]
    ref = deserialize_message(reference, JointTrajectory) if reference is not None else None
    q_d = None
    if ref is not None and ref.points and JOINT in ref.joint_names:
        q_d = ref.points[0].positions[list(ref.joint_names).index(JOINT)]
    delta_p = deserialize_message(command, Float64).data if command is not None else 0.0
    return marker_array(arm_parts(q, q_d, delta_p), js.header.stamp)
