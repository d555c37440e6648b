"""What depends on rclpy's private internals (rclpy 7.1.6), in one place: an rclpy upgrade
audits this file."""

from __future__ import annotations

from rclpy.impl.implementation_singleton import rclpy_implementation as _rcl
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

__all__ = ["unserved_subscription"]


def unserved_subscription(node: Node, msg_type, topic: str, qos: QoSProfile):
    """A subscription handle of ``node`` made as ``Node.create_subscription`` makes one, but
    that no executor serves: its owner takes from it when it wants (``take_message``, or rcl's
    take on its ``pointer``) and destroys it before the node, which does not know it."""
    check_is_valid_msg_type(msg_type)  # loads the type support the constructor needs
    with node.handle:
        return _rcl.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())

