"""A node's clocks: a timer on wall time whatever the node's clock, and the node's sim time
set from the ``/clock`` messages the node takes anyway.

:func:`wall_timer` runs on the steady clock: watchdogs and pacing must go on while sim time
stands still.

With ``use_sim_time`` rclpy's ``TimeSource`` subscribes ``/clock`` itself and turns every
message into Python objects before it sets the node's clocks. A node that subscribes
``/clock`` for its own work (the reference) would so take each tick twice: two messages in
per step where one will do. :class:`SimClock` takes the TimeSource's job over: the node hands
it each raw ``/clock`` message, and it sets the node's clocks (and so runs their jump
callbacks) exactly as rclpy's would; ``use_sim_time`` still switches between the times.

A node that needs its clock only now and then (the controller checks a state's stamp against
it) has no use for a callback a millisecond: made ``polled``, :class:`SimClock` keeps a
``/clock`` subscription that no executor serves, and :meth:`SimClock.now` takes the newest
message from it when the node asks.
"""

from __future__ import annotations

from typing import Any, Callable

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from pam_arm_common import wire
from pam_arm_common.names import CLOCK
from pam_arm_common.ros.internals import unserved_subscription
from pam_arm_common.simtime import stamp_to_ns

__all__ = ["SimClock", "wall_timer"]


def wall_timer(node: Node, period: float, callback: Callable[[], Any]):
    """A timer on the steady clock: watchdogs and pacing must run on wall time even when the
    node's clock is sim time (which stands still while a lockstep run waits)."""
    return node.create_timer(period, callback, clock=RosClock(clock_type=ClockType.STEADY_TIME))


class SimClock:
    """Sets ``node``'s clocks from the ``/clock`` messages given to :meth:`on_clock` (or, when
    ``polled``, taken by :meth:`now`), in place of rclpy's own ``/clock`` subscription. Make it
    once ``use_sim_time`` has its start value; :meth:`destroy` it before the node.
    """

    def __init__(self, node: Node, polled: bool = False) -> None:
        # rclpy 7.1.6's TimeSource: its subscription goes, and it never makes another one when
        # use_sim_time is switched on again (it still switches the clocks between the times).
        source = self._source = node._time_source
        source._subscribe_to_clock_topic = lambda: None
        if source._clock_sub is not None:
            node.destroy_subscription(source._clock_sub)
            source._clock_sub = None
        self._wire = wire.clock()
        self._node, self._polled = node, None
        if polled:
            # Depth 1: what waits is the newest tick; best effort takes any publisher.
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            self._polled = unserved_subscription(node, Clock, CLOCK, qos)

    def on_clock(self, data: bytes) -> int:
        """Take one serialized ``rosgraph_msgs/Clock``: set the clocks; returns its time [ns]."""
        stamp = self._wire.read(data)
        t_ns = (stamp[0] * 1_000_000_000 + stamp[1] if stamp is not None
                else stamp_to_ns(deserialize_message(data, Clock).clock))
        source = self._source
        time = source._last_time_set = Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME)
        for clock in source._associated_clocks:
            clock.set_ros_time_override(time)
        return t_ns

    def now(self) -> int:
        """The node's clock [ns] (sim or wall time, as ``use_sim_time`` says); polled, the
        newest ``/clock`` waiting is taken first, so that it runs the clocks' jump callbacks."""
        if self._polled is not None:
            with self._polled:
                taken = self._polled.take_message(Clock, True)
            if taken is not None:
                self.on_clock(taken[0])
        return self._node.get_clock().now().nanoseconds

    def destroy(self) -> None:
        """The polled subscription goes (the node does not know it to destroy it)."""
        if self._polled is not None:
            self._polled.destroy_when_not_in_use()
            self._polled = None
