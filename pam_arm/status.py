"""``pam-arm status``: the graph's ``/diagnostics`` once, as a terminal view: each node's
latest status (level, message, values) heard within a few seconds."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.task import Future

from pam_arm_common.diagnostics import DIAGNOSTICS, LEVELS
from pam_arm_common.ros.clocks import wall_timer
from pam_arm_common.ros.process import run

__all__ = ["StatusNode", "status_command", "render"]


class StatusNode(Node):
    """Listens to ``/diagnostics`` for ``listen`` seconds of wall time, then completes
    ``finished``; ``statuses`` holds the latest status of each name; ``exit_code`` is 1 when
    nothing was heard."""

    def __init__(self, listen: float = 2.5, **kwargs) -> None:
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

    def _check(self) -> None:
        if time.monotonic() >= self._until and not self.finished.done():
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


def status_command(listen: float = 2.5) -> int:
    return run(lambda context: [StatusNode(listen, context=context)])
