"""``/diagnostics`` from every node, as ``diagnostic_updater`` publishes them: one
``diagnostic_msgs/DiagnosticArray`` a second (wall time) holding the node's status, named
``"<node>: <task>"`` (the node with its namespace, e.g. ``arm2/pam_arm_sim: loop``; none
for the root one) with the node's full name as hardware id, a level (OK, WARN, ERROR), a
one-line message and key/values. The array is stamped with the node's time: sim time for the
nodes that follow ``/clock``, and the plant's own sim time for the plant.

A node hands :class:`Diagnostics` a function returning a
:class:`pam_arm_common.diagnostics.Report`; nothing else of ROS is needed to say how a node is
doing, so the reports are tested as plain values.
"""

from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.time import Time

from pam_arm_common.diagnostics import DIAGNOSTICS, Report
from pam_arm_common.ros.clocks import wall_timer

__all__ = ["Diagnostics"]


def status_message(node: Node, task: str, report: Report) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=report.level, name=f"{node.get_fully_qualified_name().lstrip('/')}: {task}",
        message=report.message,
        hardware_id=node.get_fully_qualified_name(),
        values=[KeyValue(key=k, value=str(v)) for k, v in report.values.items()])


class Diagnostics:
    """Publishes ``task``'s :class:`Report` on ``/diagnostics`` every ``period`` s of wall time
    (a node whose loop is stalled on sim time must still say so), stamped with ``stamp()``
    [ns] when given (the plant, whose clock is wall time, gives its sim time), else with the
    node's clock.
    """

    def __init__(self, node: Node, task: str, report: Callable[[], Report],
                 period: float = 1.0, stamp: Callable[[], int] | None = None) -> None:
        self._node, self._task, self._report = node, task, report
        self._stamp = stamp
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._timer = wall_timer(node, period, self.publish)

    def publish(self) -> None:
        msg = DiagnosticArray(status=[status_message(self._node, self._task, self._report())])
        msg.header.stamp = (self._node.get_clock().now() if self._stamp is None
                            else Time(nanoseconds=self._stamp())).to_msg()
        self._pub.publish(msg)
