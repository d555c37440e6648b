"""The serialized templates are byte for byte what an ordinary rclpy publisher puts on the
wire, but for the padding, which a template sets to 0: a raw subscription receives a plain
publisher's message, and the template's bytes for the same values must equal it (rosbags and
other readers refuse a message of another length)."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, MultiArrayLayout
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pam_arm_common import wire
from pam_arm_common.names import JOINT, STATE_FIELDS
from pam_arm_common.ros.qos import LOOP_QOS


def _stamped(msg, sec, nanosec):
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


def _clock(sec, nanosec):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = sec, nanosec
    return msg


N = len(STATE_FIELDS)
CASES = {
    "joint_state": (lambda: wire.joint_state(JOINT), (12, 345, 1.25, -0.5, 3.75),
                    lambda v: _stamped(
        JointState(name=[JOINT], position=[v[2]], velocity=[v[3]], effort=[v[4]]), v[0], v[1])),
    "reference": (lambda: wire.reference(JOINT), (3, 999, 0.5, -1.5, 2.5), lambda v: _stamped(
        JointTrajectory(joint_names=[JOINT], points=[JointTrajectoryPoint(
            positions=[v[2]], velocities=[v[3]], accelerations=[v[4]])]), v[0], v[1])),
    "clock": (wire.clock, (7, 8), lambda v: _clock(*v)),
    "delta_p": (wire.float64, (-123.5,), lambda v: Float64(data=v[0])),
    "controller_state": (lambda: wire.float64_array(STATE_FIELDS),
                         tuple(float(i) - 4.5 for i in range(N)),
                         lambda v: Float64MultiArray(layout=MultiArrayLayout(dim=[
                             MultiArrayDimension(label=",".join(STATE_FIELDS), size=N, stride=N)]),
                             data=list(v))),
}


@pytest.mark.parametrize("kind", CASES)
def test_template_bytes_are_what_a_plain_publisher_sends(kind, context, executor, spin_until):
    from rclpy.node import Node

    make, values, message = CASES[kind]
    msg = message(values)
    node = Node("wire_probe", context=context)
    received = []
    node.create_subscription(type(msg), "wire", received.append, LOOP_QOS, raw=True)
    pub = node.create_publisher(type(msg), "wire", LOOP_QOS)
    executor.add_node(node)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, timeout=10)
    pub.publish(msg)
    assert spin_until(executor, lambda: received, timeout=10)
    sent = bytearray(received[0])
    for i in wire.padding(msg):  # whatever the publisher's memory held: the template has 0
        sent[i] = 0
    assert make().write(*values) == bytes(sent)
    node.destroy_node()


def test_serialize_message_pads_a_trajectory_the_wire_does_not():
    # Why the templates do not take serialize_message's bytes as they are.
    _, values, message = CASES["reference"]
    msg = message(values)
    assert len(serialize_message(msg)) == len(wire.wire_bytes(msg)) + 4
    assert serialize_message(msg)[:-4] == wire.wire_bytes(msg)
