"""The reference node ``pam_arm_reference``: q_d, q̇_d, q̈_d for every tick of sim time.

Subscribes ``/clock`` and, for each tick t, publishes ``reference``
(trajectory_msgs/JointTrajectory, joint ``elbow``, one point with positions, velocities and
accelerations = q_d(t), q̇_d(t), q̈_d(t), header stamp = t). Being driven by the clock, it
runs at the plant's rate in both time modes; ``profile`` and every trajectory parameter can be
changed while running. ``/diagnostics`` (``pam_arm_reference: reference``, 1 Hz, stamped in
sim time): the trajectory, the references published and those left out (WARN when any was
not finite, or while it waits for the controller to match ``reference``).
"""

from __future__ import annotations

import math

from rclpy.node import Node

from pam_arm_common import wire
from pam_arm_common.diagnostics import WARN, Report
from pam_arm_common.names import CLOCK, JOINT, REFERENCE, REFERENCE_NODE
from pam_arm_common.ros.clocks import SimClock, wall_timer
from pam_arm_common.ros.diagnostics import Diagnostics
from pam_arm_common.ros.graph import reaches_all
from pam_arm_common.ros.messages import topic_class
from pam_arm_common.ros.parameters import ConfigParameters, use_sim_time_by_default
from pam_arm_common.ros.process import run
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.simtime import ns_to_sec_nanosec, seconds
from pam_arm_common.usage import answer_help
from pam_arm_reference.trajectories import ReferenceConfig, make_reference

__all__ = ["ReferenceNode", "main"]


class ReferenceNode(Node):
    """Publishes the reference for each ``/clock`` tick (see the module docstring)."""

    def __init__(self, node_name: str = REFERENCE_NODE, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        use_sim_time_by_default(self)
        self.params = ConfigParameters(self, ReferenceConfig, self._on_parameters)
        self.trajectory = make_reference(self.params.config)
        self.failed = 0  #: references not published because they were not finite
        self.published = 0  #: references published
        # The node's own clock is set from the /clock it takes anyway: one message in a step.
        self._sim_clock = SimClock(self)
        # Serialized in and out (pam_arm_common.wire): the same bytes, a fraction of the cost.
        self._reference_wire = wire.reference(JOINT)
        self._msg = b""
        self._pub = self.create_publisher(topic_class(REFERENCE), REFERENCE, LOOP_QOS)
        self.create_subscription(topic_class(CLOCK), CLOCK, self._on_clock, LOOP_QOS, raw=True)
        # Until the controller's subscription (and those of the nodes in wait_for) is matched,
        # the newest reference is held and sent from this timer: lost, the first one would
        # stall a lockstep run, or be missing from its bag.
        self._held = False
        self._until_matched = wall_timer(self, 0.01, self._send_held)
        Diagnostics(self, "reference", self.report)
        self.get_logger().info(f"reference: {self.trajectory}")

    def _on_parameters(self, cfg: ReferenceConfig, names: set) -> None:
        self.trajectory = make_reference(cfg)
        self.get_logger().info(f"reference now {self.trajectory}")

    def _on_clock(self, data: bytes) -> None:
        t_ns = self._sim_clock.on_clock(data)
        sec, nanosec = ns_to_sec_nanosec(t_ns)
        t = seconds(t_ns)
        q_d, qdot_d, qddot_d = self.trajectory(t)
        if not (math.isfinite(q_d) and math.isfinite(qdot_d) and math.isfinite(qddot_d)):
            # The config bounds the trajectory; this guards what no bound foresaw. Nothing is
            # sent rather than ±inf: the controller then says the reference is late.
            self.failed += 1
            self.get_logger().error(f"reference at t = {t:g} s is not finite ({q_d!r}, "
                                    f"{qdot_d!r}, {qddot_d!r}): not published; "
                                    f"{self.failed} so far", throttle_duration_sec=1.0)
            return
        out = self._msg = self._reference_wire.write(sec, nanosec, q_d, qdot_d, qddot_d)
        if self._until_matched is None:
            self._pub.publish(out)
            self.published += 1
        else:
            self._held = True
            self._send_held()

    def report(self) -> Report:
        """What the node has published so far, for ``/diagnostics``."""
        r = Report(values={"profile": self.params.config.profile,
                           "trajectory": str(self.trajectory),
                           "sim time [s]": f"{self.get_clock().now().nanoseconds / 1e9:.3f}",
                           "published": self.published, "not finite": self.failed},
                   message=f"{self.params.config.profile}, {self.published} published")
        if self.failed:
            r.worse(WARN, f"{self.failed} references were not finite: not published")
        elif self._until_matched is not None:
            r.worse(WARN, "waiting for the controller (and wait_for) to match reference")
        return r

    def _send_held(self) -> None:
        if self._held and reaches_all(self, self._pub, self.params.config.wait_for):
            self._pub.publish(self._msg)
            self.published += 1
            self._held = False
            self.destroy_timer(self._until_matched)
            self._until_matched = None


def main(args: list[str] | None = None) -> int:
    """Console script ``pam-arm-reference``."""
    if answer_help("pam-arm-reference", __doc__, ReferenceConfig, args):
        return 0
    return run(lambda context: [ReferenceNode(context=context)], args)


if __name__ == "__main__":
    raise SystemExit(main())
