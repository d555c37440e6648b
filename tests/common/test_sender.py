"""SenderSubscription: each message taken with the gid of the publisher that sent it, the
gid the graph shows for that publisher."""

from __future__ import annotations

import pytest
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64

from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.ros.sender import SenderSubscription

TOPIC = "/sender_test"


def test_two_publishers_messages_are_told_apart_by_gid(context, executor, spin_until):
    reader = Node("reader", context=context)
    writers = [Node(name, context=context) for name in ("first", "second")]
    pubs = [w.create_publisher(Float64, TOPIC, LOOP_QOS) for w in writers]
    senders = SenderSubscription(reader, Float64, TOPIC, LOOP_QOS)
    try:
        assert senders.take() is None
        assert spin_until(executor, lambda: all(p.get_subscription_count() for p in pubs))
        gids = {bytes(i.endpoint_gid): i.node_name
                for i in reader.get_publishers_info_by_topic(TOPIC)}
        assert sorted(gids.values()) == ["first", "second"]
        # Interleaved, so that order alone could not tell them apart: first sends k, second -k.
        for k in range(1, 51):
            pubs[k % 3 == 0].publish(Float64(data=float(k) * (-1 if k % 3 == 0 else 1)))
        got: list[tuple[float, str]] = []

        def all_taken() -> bool:
            while (taken := senders.take()) is not None:
                data, gid = taken
                got.append((deserialize_message(data, Float64).data, gids[gid]))
            return len(got) == 50

        assert spin_until(executor, all_taken, timeout=10)
        # Each publisher's in its order (DDS keeps that; it promises none across publishers).
        assert [v for v, name in got if name == "first"] == [
            float(k) for k in range(1, 51) if k % 3]
        assert [v for v, name in got if name == "second"] == [
            -float(k) for k in range(1, 51) if k % 3 == 0]
        assert senders.take() is None
    finally:
        senders.destroy()
        for node in (reader, *writers):
            node.destroy_node()
    senders.destroy()  # twice: nothing
    with pytest.raises(RuntimeError, match="/sender_test was destroyed"):
        senders.take()
