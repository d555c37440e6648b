"""A subscription that says who sent each message.

rclpy 7.1.6 gives a subscriber the message and, at most, its timestamps and sequence
numbers: not the publisher's gid, so two publishers of one topic cannot be told apart
message by message. rcl has it: ``rcl_take_serialized_message`` fills an
``rmw_message_info_t`` that holds ``publisher_gid``, the gid the graph shows for that
publisher (``endpoint_gid`` of ``Node.get_publishers_info_by_topic``). :class:`SenderSubscription`
calls it (through ctypes, :class:`pam_arm_common.ros.internals.SerializedTaker`) on a
subscription made as rclpy makes one but that no executor serves (as the polled ``/clock``
of :mod:`pam_arm_common.ros.clocks`): the owner polls :meth:`SenderSubscription.take`.

One subscription has one buffer: take from one thread only.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile

from pam_arm_common.ros.internals import SerializedTaker, UnservedSubscription

__all__ = ["SenderSubscription"]


class SenderSubscription:
    """A subscription of ``topic`` that ``node`` polls: :meth:`take` gives each waiting
    message serialized, with the gid of its publisher. :meth:`destroy` it before the node.
    """

    def __init__(self, node: Node, msg_type, topic: str, qos: QoSProfile) -> None:
        self._subscription: UnservedSubscription | None = UnservedSubscription(
            node, msg_type, topic, qos)
        self.topic_name: str = self._subscription.topic_name
        try:
            self._taker = SerializedTaker(self._subscription)
        except MemoryError:
            self._subscription.destroy()
            raise

    def take(self) -> tuple[bytes, bytes] | None:
        """The next message waiting (serialized) and its publisher's gid (16 bytes, as
        ``TopicEndpointInfo.endpoint_gid``), or None when none waits.
        """
        if self._subscription is None:
            raise RuntimeError(f"the subscription of {self.topic_name} was destroyed")
        return self._taker.take()

    def destroy(self) -> None:
        """The subscription and its buffer go; a second call does nothing."""
        if self._subscription is None:
            return
        self._subscription.destroy()
        self._subscription = None
        self._taker.close()
