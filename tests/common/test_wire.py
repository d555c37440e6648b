"""The serialized templates write rclpy's bytes (with the padding zeroed) and read only their
own layout, whatever another process left in its padding."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pam_arm_common import wire
from pam_arm_common.names import STATE_FIELDS


@pytest.fixture
def rng():
    """Seeded per test: a test's values do not depend on which tests ran before it."""
    return np.random.default_rng(7)


def _values(rng, n):
    return [float(v) for v in rng.normal(scale=1e3, size=n)]


def test_joint_state_bytes_are_rclpys(rng):
    t = wire.joint_state("elbow")
    for _ in range(20):
        sec, nsec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
        q, qd, tau = _values(rng, 3)
        msg = JointState(name=["elbow"], position=[q], velocity=[qd], effort=[tau])
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        data = t.write(sec, nsec, q, qd, tau)
        assert data == wire.canonical_bytes(msg)
        assert t.read(data) == (sec, nsec, q, qd, tau)


def test_reference_clock_float64_and_state_array_bytes_are_rclpys(rng):
    ref = wire.reference("elbow")
    q, qd, qdd = _values(rng, 3)
    msg = JointTrajectory(joint_names=["elbow"], points=[JointTrajectoryPoint(
        positions=[q], velocities=[qd], accelerations=[qdd])])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 5, 6
    assert ref.write(5, 6, q, qd, qdd) == wire.canonical_bytes(msg)

    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 7, 8
    assert wire.clock().write(7, 8) == serialize_message(clock)
    assert wire.float64().write(q) == serialize_message(Float64(data=q))

    values = _values(rng, len(STATE_FIELDS))
    data = wire.float64_array(STATE_FIELDS).write(*values)
    back = deserialize_message(data, Float64MultiArray)
    assert list(back.data) == values
    assert back.layout.dim[0].label == ",".join(STATE_FIELDS)


@pytest.mark.parametrize("msg", [
    JointState(name=["shoulder"], position=[1.0], velocity=[0.0], effort=[0.0]),   # another joint
    JointState(name=["elbow", "wrist"], position=[1.0, 2.0], velocity=[0.0, 0.0],
               effort=[0.0, 0.0]),
    JointState(name=["elbow"], position=[1.0], velocity=[0.0], effort=[]),         # no effort
])
def test_other_layouts_are_not_read(msg):
    assert wire.joint_state("elbow").read(serialize_message(msg)) is None


def test_a_frame_id_changes_the_layout():
    msg = JointState(name=["elbow"], position=[1.0], velocity=[0.0], effort=[0.0])
    msg.header.frame_id = "base"
    assert wire.joint_state("elbow").read(serialize_message(msg)) is None


def test_a_template_reads_a_message_whatever_its_padding_holds():
    # Another process's serializer leaves its padding as its memory held: the fast path must
    # still take the message, and write zeros itself.
    t = wire.joint_state("elbow")
    msg = JointState(name=["elbow"], position=[1.5], velocity=[-2.0], effort=[0.25])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 4
    pads = wire.padding(msg)
    assert pads == [17, 18, 19, 34, 35, 40, 41, 42, 43, 56, 57, 58, 59, 72, 73, 74, 75]
    dirty = bytearray(t.write(3, 4, 1.5, -2.0, 0.25))
    assert all(dirty[i] == 0 for i in pads)
    for i in pads:
        dirty[i] = 0xA5
    assert deserialize_message(bytes(dirty), JointState) == msg
    assert t.read(bytes(dirty)) == (3, 4, 1.5, -2.0, 0.25)
