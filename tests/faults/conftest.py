"""What the fault tests share: nodes as processes that a test can kill, a record of the
plant's steps, and a scripted stand-in for the controller.

The processes the tests kill run with a Fast DDS lease of 2 s (an XML profile), so that the
others notice a death in 2 s instead of the default 20 s; nothing else depends on it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pam_arm import graph
from pam_arm_common.names import DELTA_P, JOINT_STATES
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.simtime import stamp_to_ns

__all__ = ["ScriptedController"]

#: Fast DDS profile for a process that the test kills: its participant is dropped by the
#: others 2 s after it stops announcing itself (default 20 s).
SHORT_LEASE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="short_lease" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>2</sec></leaseDuration>
          <leaseAnnouncement><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


@pytest.fixture
def start_node(processes, tmp_path):
    """``start_node(node, tag, **parameters)``: the node of that default name (e.g.
    ``pam_arm_controller``) as its own process with a short DDS lease; output in
    ``<module>_<tag>.log``. Stopped at the end of the test if still running."""
    profile = tmp_path / "short_lease.xml"
    profile.write_text(SHORT_LEASE)
    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))

    def start(node: str, tag: str, **values) -> subprocess.Popen:
        module = graph.NODES[node]
        cmd = [sys.executable, "-m", module, "--ros-args", *graph.ros_arguments(values)]
        return processes.start(cmd, log=f"{module}_{tag}", env=env)

    return start


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL: the process dies without a word to its peers."""
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=20) == -signal.SIGKILL


@pytest.fixture(name="kill", scope="session")
def _kill_fixture():
    """:func:`kill`: ``kill(proc)``."""
    return kill


def record_steps(plant_node) -> list[tuple[int, bool, float]]:
    """(k after the step, in the safe state, ΔP applied over the step) for every step the
    plant node takes from now on (observes ``Plant.step``, changes nothing)."""
    log: list[tuple[int, bool, float]] = []
    plant = plant_node.plant
    inner = plant.step

    def step(delta_p: float) -> None:
        inner(delta_p)
        log.append((plant.k, plant_node.safe, plant.applied))

    plant.step = step
    return log


@pytest.fixture(name="record_steps", scope="session")
def _record_steps_fixture():
    """:func:`record_steps`: ``steps = record_steps(plant_node)``."""
    return record_steps


class ScriptedController(Node):
    """Stands in for the controller: answers each state stamp once with the next ΔP of a
    script (then nothing)."""

    def __init__(self, context, script):
        super().__init__("scripted_controller", context=context)
        self.script = list(script)
        self.answered: set[int] = set()
        self.pub = self.create_publisher(Float64, DELTA_P, LOOP_QOS)
        self.create_subscription(JointState, JOINT_STATES, self._on_state, LOOP_QOS)

    def _on_state(self, msg: JointState) -> None:
        t = stamp_to_ns(msg.header.stamp)
        if t in self.answered or not self.script:
            return
        self.answered.add(t)
        self.pub.publish(Float64(data=self.script.pop(0)))


@pytest.fixture
def scripted_controller(context):
    """``scripted_controller(script)``: a :class:`ScriptedController` on the test's context."""
    return lambda script: ScriptedController(context, script)
