"""The bridge's sim time is read from ``/clock`` as every pam-arm node reads it
(:class:`pam_arm_common.ros.clocks.SimClock`: the wire layout, else rclpy's deserializer), so
a big-endian ``/clock`` gives the bridge the time the reference node takes from it."""

from __future__ import annotations

import struct

from pam_arm_common import wire
from pam_arm_live.bridge import BridgeNode
from pam_arm_reference.node import ReferenceNode

BIG_ENDIAN = b"\x00\x00\x00\x00"  # CDR_BE encapsulation, no options


def test_a_big_endian_clock_is_read_as_the_nodes_read_it(context, params):
    bridge = BridgeNode(context=context, parameter_overrides=params(port=0))
    reference = ReferenceNode(context=context)
    forwarded = []
    try:
        on_clock = bridge._clock_then(forwarded.append)
        for data in (BIG_ENDIAN + struct.pack(">iI", 12, 345), wire.clock().write(13, 7)):
            on_clock(data)
            reference._on_clock(data)
            t = reference.get_clock().now().nanoseconds
            assert bridge.get_clock().now().nanoseconds == bridge._stamp() == t
        assert t == 13_000_000_007 and forwarded[0][4:] == struct.pack(">iI", 12, 345)
    finally:
        bridge.close()
        bridge.destroy_node()
        reference.destroy_node()
