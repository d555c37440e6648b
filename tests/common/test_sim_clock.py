"""SimClock: a node's sim time set from the /clock messages it takes itself, in place of
rclpy's own /clock subscription, with the same clocks, jump callbacks and use_sim_time."""

from __future__ import annotations

from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from pam_arm_common import wire
from pam_arm_common.ros.clocks import SimClock
from pam_arm_reference.node import ReferenceNode


def _clock_subscriptions(node: Node) -> int:
    return sum(1 for s in node.subscriptions if s.topic_name == "/clock")


def test_the_clocks_follow_the_messages_given_and_no_subscription_is_left(context):
    node = Node("sim_clock_test", context=context,
                parameter_overrides=[Parameter("use_sim_time", value=True)])
    try:
        assert _clock_subscriptions(node) == 1  # rclpy's
        sim = SimClock(node)
        assert _clock_subscriptions(node) == 0
        jumps = []
        handle = node.get_clock().create_jump_callback(  # kept: rcl holds no reference
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=False), post_callback=jumps.append)
        assert sim.on_clock(wire.clock().write(12, 500_000_000)) == 12_500_000_000
        assert node.get_clock().now().nanoseconds == 12_500_000_000
        # Another layout takes the ordinary path.
        other = Clock()
        other.clock.sec = 13
        assert sim.on_clock(serialize_message(other)) == 13_000_000_000
        assert jumps == [] and handle is not None
        sim.on_clock(wire.clock().write(1, 0))  # back: a new run
        assert len(jumps) == 1 and node.get_clock().now().nanoseconds == 1_000_000_000
        node.set_parameters([Parameter("use_sim_time", value=False)])
        assert node.get_clock().now().nanoseconds > 1_000_000_000_000  # wall time
        node.set_parameters([Parameter("use_sim_time", value=True)])
        assert _clock_subscriptions(node) == 0  # not made again
        assert node.get_clock().now().nanoseconds == 1_000_000_000
    finally:
        node.destroy_node()


def test_the_reference_takes_clock_once(context):
    node = ReferenceNode(context=context)
    try:
        assert _clock_subscriptions(node) == 1  # its own; the node's clock is set from it
        node._on_clock(wire.clock().write(2, 0))
        assert node.get_clock().now().nanoseconds == 2_000_000_000
    finally:
        node.destroy_node()


def test_polled_the_clock_is_taken_when_asked_and_no_executor_serves_it(context, executor,
                                                                        spin_until):
    from pam_arm_common.ros.qos import LOOP_QOS
    from pam_arm_control.node import ControllerNode

    node = ControllerNode(context=context)
    plant = Node("clock_source", context=context)
    try:
        assert _clock_subscriptions(node) == 0  # neither rclpy's nor one of its own
        pub = plant.create_publisher(Clock, "/clock", LOOP_QOS)
        executor.add_node(plant)
        assert spin_until(executor, lambda: pub.get_subscription_count() == 1)  # the graph sees it
        # In one process the middleware hands a sample to its readers within publish(): both
        # ticks wait when now() is called, and depth 1 leaves the newest alone.
        clock = wire.clock()
        for sec in (3, 7):
            pub.publish(clock.write(sec, 0))
        assert node._sim_clock.now() == 7_000_000_000
        jumps = []
        handle = node.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=False), post_callback=jumps.append)
        pub.publish(clock.write(1, 0))
        assert node._sim_clock.now() == 1_000_000_000
        assert len(jumps) == 1 and handle is not None  # back: the jump callbacks ran
        assert node._sim_clock.now() == 1_000_000_000  # nothing new waits: the last one holds
    finally:
        node.destroy_node()
        plant.destroy_node()
