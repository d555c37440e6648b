"""``/diagnostics`` from every node, as ``diagnostic_updater`` publishes them: one
``diagnostic_msgs/DiagnosticArray`` a second (wall time) holding the node's status, named
``"<node>: <task>"``, with a level (OK, WARN, ERROR), a one-line message and key/values.

A node hands :class:`Diagnostics` a function returning a
:class:`pam_arm_common.diagnostics.Report`; nothing else of ROS is needed to say how a node is
doing, so the reports are tested as plain values.
"""

from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from pam_arm_common.diagnostics import DIAGNOSTICS, Report
from pam_arm_common.ros.clocks import wall_timer

__all__ = ["Diagnostics"]


def status_message(node: Node, task: str, report: Report) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=report.level, name=f"{node.get_name()}: {task}", message=report.message,
        hardware_id=node.get_fully_qualified_name(),
        values=[KeyValue(key=k, value=str(v)) for k, v in report.values.items()])


class Diagnostics:
    """Publishes ``task``'s :class:`Report` on ``/diagnostics`` every ``period`` s of wall time
    (a node whose loop is stalled on sim time must still say so)."""

    def __init__(self, node: Node, task: str, report: Callable[[], Report],
                 period: float = 1.0) -> None:
        self._node, self._task, self._report = node, task, report
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._timer = wall_timer(node, period, self.publish)

    def publish(self) -> None:
        msg = DiagnosticArray(status=[status_message(self._node, self._task, self._report())])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)
