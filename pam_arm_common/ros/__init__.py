"""The rclpy side of :mod:`pam_arm_common`: what every node's glue shares. Importing this
package imports nothing; each module is imported for what it holds.


- :mod:`~pam_arm_common.ros.process`: :func:`run`, the main() of every process, and
  :class:`StartupError`;
- :mod:`~pam_arm_common.ros.parameters`: a node's parameters declared from a config schema;
- :mod:`~pam_arm_common.ros.qos`: the loop topics' QoS, and rosbag2's QoS rules;
- :mod:`~pam_arm_common.ros.messages`: message classes by type name;
- :mod:`~pam_arm_common.ros.graph`: questions to the graph (matched, node_key, reaches_all);
- :mod:`~pam_arm_common.ros.clocks`: a wall-time timer, and sim time from ``/clock``;
- :mod:`~pam_arm_common.ros.realtime`: SCHED_FIFO priority and the garbage collector;
- :mod:`~pam_arm_common.ros.sender`: a subscription that says who sent each message;
- :mod:`~pam_arm_common.ros.diagnostics`: ``/diagnostics`` publishing;
- :mod:`~pam_arm_common.ros.internals`: every use of rclpy's private internals.
"""
