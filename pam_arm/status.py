"""``pam-arm status``: the graph's ``/diagnostics`` once, as a terminal view: each node's
latest status (level, message, values).

It waits for what it needs rather than a fixed time: until every node seen publishing
``/diagnostics`` has been heard (a node's statuses carry its full name as hardware id), or
``listen`` seconds at most. Discovery on this machine can take seconds, and each node
publishes once a second, so a fixed short wait could end before the first array came.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.task import Future

from pam_arm_common.diagnostics import DIAGNOSTICS, LEVELS
from pam_arm_common.ros.clocks import wall_timer
from pam_arm_common.ros.process import run

__all__ = ["StatusNode", "status_command", "render"]

#: The most ``pam-arm status`` waits by default [s] (it ends sooner once all are heard).
LISTEN = 10.0


class StatusNode(Node):
    """Listens to ``/diagnostics`` until every node publishing it has been heard, or for
    ``listen`` seconds of wall time at most, then completes ``finished``; ``statuses`` holds
    the latest status of each name; ``exit_code`` is 1 when nothing was heard.
    """

    def __init__(self, listen: float = LISTEN, **kwargs) -> None:
        super().__init__("pam_arm_status", start_parameter_services=False, **kwargs)
        self.statuses: dict = {}
        self.finished = Future()
        self.exit_code = 1
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_array, 10)
        self._until = time.monotonic() + listen
        wall_timer(self, 0.1, self._check)

    def _on_array(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.statuses[status.name] = status

    def unheard(self) -> set[str]:
        """Full names of the nodes publishing ``/diagnostics`` that have not been heard."""
        publishers = {f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in self.get_publishers_info_by_topic(DIAGNOSTICS)}
        return publishers - {s.hardware_id for s in self.statuses.values()}

    def _check(self) -> None:
        if self.finished.done():
            return
        if self.statuses and not self.unheard() or time.monotonic() >= self._until:
            self.exit_code = 0 if self.statuses else 1
            print(render(self.statuses) if self.statuses else
                  "no /diagnostics heard (is a graph running on this ROS_DOMAIN_ID?)")
            self.finished.set_result(True)


def render(statuses: dict) -> str:
    """One block per status, worst first: ``[WARN] pam_arm_sim: loop — message`` then values."""
    lines = []
    for s in sorted(statuses.values(), key=lambda s: (-ord(s.level), s.name)):
        level = LEVELS.get(s.level, str(s.level))
        lines.append(f"[{level}] {s.name} — {s.message}")
        lines += [f"    {kv.key}: {kv.value}" for kv in s.values]
    return "\n".join(lines)


def status_command(listen: float = LISTEN) -> int:
    """Print the ``/diagnostics`` heard for ``listen`` [s], worst first; returns the exit code."""
    return run(lambda context: [StatusNode(listen, context=context)])
