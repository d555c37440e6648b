"""How a node is doing, as a value: the levels of ``/diagnostics`` and a :class:`Report`.

No ROS here. Every node says how each of its tasks is doing in a :class:`Report` (a level, a
one-line message, key/values), tested as a plain value; :mod:`pam_arm_common.ros.diagnostics`
publishes it as ``diagnostic_updater`` does: one ``diagnostic_msgs/DiagnosticArray`` a second
on :data:`DIAGNOSTICS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["OK", "WARN", "ERROR", "LEVELS", "DIAGNOSTICS", "Report"]

#: The levels of ``diagnostic_msgs/DiagnosticStatus`` (its constants OK, WARN, ERROR, STALE),
#: as the bytes rclpy gives them.
OK, WARN, ERROR, STALE = b"\x00", b"\x01", b"\x02", b"\x03"
#: Level → its name, as ``ros2 topic echo /diagnostics`` readers know them.
LEVELS = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
#: The topic, absolute as in ROS (aggregators and Foxglove's panel read it there).
DIAGNOSTICS = "/diagnostics"


@dataclass
class Report:
    """How one task of a node is doing: the worst level found, and why."""

    level: bytes = OK
    message: str = "OK"
    values: dict = field(default_factory=dict)

    def worse(self, level: bytes, message: str) -> None:
        """Raise the level to ``level`` (if higher), with ``message`` as the reason."""
        if level > self.level:
            self.level, self.message = level, message
