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

from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from pam_arm_common import wire
from pam_arm_common.names import CLOCK
from pam_arm_common.ros.internals import (
    UnservedSubscription,
    set_ros_time,
    take_over_time_source,
)
from pam_arm_common.ros.messages import topic_class
from pam_arm_common.simtime import stamp_to_ns

__all__ = ["SimClock", "wall_timer"]


def wall_timer(node: Node, period: float, callback: Callable[[], Any]):
    """A timer on the steady clock: watchdogs and pacing must run on wall time even when the
    node's clock is sim time (which stands still while a lockstep run waits).
    """
    return node.create_timer(period, callback, clock=RosClock(clock_type=ClockType.STEADY_TIME))


class SimClock:
    """Sets ``node``'s clocks from the ``/clock`` messages given to :meth:`on_clock` (or, when
    ``polled``, taken by :meth:`now`), in place of rclpy's own ``/clock`` subscription. Make it
    once ``use_sim_time`` has its start value; :meth:`destroy` it before the node.
    """

    def __init__(self, node: Node, polled: bool = False) -> None:
        self._source = take_over_time_source(node)
        self._wire = wire.clock()
        self._node, self._polled = node, None
        if polled:
            # Depth 1: what waits is the newest tick; best effort takes any publisher.
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            self._polled = UnservedSubscription(node, topic_class(CLOCK), CLOCK, qos)

    def on_clock(self, data: bytes) -> int:
        """Take one serialized ``rosgraph_msgs/Clock``: set the clocks; returns its time [ns]."""
        stamp = self._wire.read(data)
        t_ns = (stamp[0] * 1_000_000_000 + stamp[1] if stamp is not None
                else stamp_to_ns(deserialize_message(data, topic_class(CLOCK)).clock))
        set_ros_time(self._source, t_ns)
        return t_ns

    def now(self) -> int:
        """The node's clock [ns] (sim or wall time, as ``use_sim_time`` says); polled, the
        newest ``/clock`` waiting is taken first, so that it runs the clocks' jump callbacks.
        """
        if self._polled is not None:
            taken = self._polled.take()
            if taken is not None:
                self.on_clock(taken)
        return self._node.get_clock().now().nanoseconds

    def destroy(self) -> None:
        """The polled subscription goes (the node does not know it to destroy it)."""
        if self._polled is not None:
            self._polled.destroy()
            self._polled = None
