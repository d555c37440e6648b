"""More than one host (issue 5, item 2): the plant and the controller in two network
namespaces joined by a veth pair, the lockstep loop over that link.

The test makes two namespaces and one veth pair with a private /30 (10.255.213.0/30: the
plant's side .1, the controller's .2; nothing else has these addresses, the root namespace
never sees them) and removes them afterwards, whatever happened. In namespace A run the
plant (with a probe in its process, so that it records every state it publishes) and the
reference; in namespace B the controller. Their DDS discovery is set up three ways, one test
each, all reaching only the addresses inside the namespaces:

* ``multicast``: the Fast DDS default (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``); a
  namespace has only ``lo`` and its veth end, so the multicast goes nowhere else;
* ``static_peers``: no multicast at all, unicast discovery of exactly the given addresses
  (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` with ``ROS_STATIC_PEERS`` = the other side);
* ``xml_profile``: a Fast DDS XML profile (``FASTRTPS_DEFAULT_PROFILES_FILE``) that puts
  the participant on the veth address only (UDPv4, interface whitelist, no shared memory)
  with the two addresses as initial peers (``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``
  so that the rmw leaves the profile alone).

Each shows that the trajectory over the link is the offline simulator's (max |Δq| ≤ 1e-9),
and that the loop's messages really crossed the veth (its packet counters). Skipped, with
the reason, when not root or ``ip netns`` is not there.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pam_arm_analysis.loop.simulate import Scenario, simulate

pytestmark = [pytest.mark.netns, pytest.mark.subprocess]

SUBNET = "10.255.213.{}"  # a private /30: .1 = namespace A (plant), .2 = namespace B
STEPS = 2000


def _why_not() -> str | None:
    if os.geteuid() != 0:
        return "needs root to create network namespaces (run the tests as root)"
    if shutil.which("ip") is None:
        return "the `ip` tool (iproute2) is not installed"
    done = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    if done.returncode != 0:
        return f"`ip netns` does not work here: {done.stderr.strip()}"
    return None


_REASON = _why_not()
if _REASON:
    print(f"test_netns skipped: {_REASON}", file=sys.stderr)
    pytestmark.append(pytest.mark.skip(reason=_REASON))


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")


@pytest.fixture
def link():
    """Namespaces A and B joined by a veth pair with the /30; removed at the end."""
    tag = f"{os.getpid() % 100000}"
    a, b = f"pamarm{tag}a", f"pamarm{tag}b"
    va, vb = f"pam{tag}a", f"pam{tag}b"  # interface names: at most 15 characters
    made = []
    try:
        for ns in (a, b):
            _ip("netns", "add", ns)
            made.append(ns)
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        for ns, dev, host in ((a, va, 1), (b, vb, 2)):
            _ip("-n", ns, "addr", "add", f"{SUBNET.format(host)}/30", "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
        yield {"A": (a, va, SUBNET.format(1)), "B": (b, vb, SUBNET.format(2))}
    finally:
        for ns in made:  # deleting a namespace deletes its veth end, and so the pair
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)
        left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert a not in left and b not in left, left


def _packets(ns: str, dev: str) -> tuple[int, int]:
    """(rx, tx) packets of ``dev`` inside namespace ``ns``."""
    out = subprocess.run(["ip", "-n", ns, "-s", "-j", "link", "show", dev], capture_output=True,
                         text=True, check=True).stdout
    stats = json.loads(out)[0]["stats64"]
    return stats["rx"]["packets"], stats["tx"]["packets"]


#: The plant with a probe in its own process (a ROS context is one DDS participant, so the
#: probe is matched before the plant's first state), writing every state it publishes.
PLANT_WITH_PROBE = textwrap.dedent('''
    import json, sys, time
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from pam_arm_sim.node import PlantNode
    from pam_arm_common.ros.qos import LOOP_QOS

    out, steps = sys.argv[1], int(sys.argv[2])
    context = rclpy.Context()
    rclpy.init(args=sys.argv, context=context)
    states = []
    probe = Node("netns_probe", context=context)
    probe.create_subscription(JointState, "joint_states", lambda m: states.append(
        (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m.position[0])), LOOP_QOS)
    plant = PlantNode(context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(probe)
    executor.add_node(plant)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and (not plant.finished.done()
                                           or len({t for t, _ in states}) < steps):
        executor.spin_once(timeout_sec=0.05)
    json.dump(states, open(out, "w"))
    code = 0 if plant.finished.done() else 1
    probe.destroy_node()
    plant.destroy_node()
    rclpy.try_shutdown(context=context)
    sys.exit(code)
''')

PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>veth_only</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>{own}</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pam_arm_netns" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>veth_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <initialPeersList>
          <locator><udpv4><address>{own}</address></udpv4></locator>
          <locator><udpv4><address>{peer}</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def _environment(way: str, own: str, peer: str, folder: Path) -> dict[str, str]:
    """The environment of a process in a namespace whose veth address is ``own``."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS",
                        "FASTRTPS_DEFAULT_PROFILES_FILE")}
    if way == "multicast":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    elif way == "static_peers":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_STATIC_PEERS"] = peer
    else:
        profile = folder / f"profile_{own}.xml"
        profile.write_text(PROFILE.format(own=own, peer=peer))
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return env


@pytest.mark.parametrize("way", ["multicast", "static_peers", "xml_profile"])
def test_lockstep_across_two_namespaces_equals_offline(link, processes, tmp_path, way):
    (a, _, addr_a), (b, vb, addr_b) = link["A"], link["B"]
    env_a = _environment(way, addr_a, addr_b, tmp_path)
    env_b = _environment(way, addr_b, addr_a, tmp_path)
    script = tmp_path / "plant_with_probe.py"
    script.write_text(PLANT_WITH_PROBE)
    states_file = tmp_path / "states.json"
    before = _packets(b, vb)

    def start(ns, env, args, name):
        return processes.start(["ip", "netns", "exec", ns, sys.executable, *args], log=name,
                               env=env)

    start(b, env_b, ["-m", "pam_arm_control.node", "--ros-args",
                     "-p", "law:=sta"], "controller")
    start(a, env_a, ["-m", "pam_arm_reference.node"], "reference")
    plant = start(a, env_a, [str(script), str(states_file), str(STEPS), "--ros-args",
                             "-p", "mode:=lockstep", "-p", f"duration:={STEPS * 1e-3}"], "plant")
    code = plant.wait(timeout=100)
    processes.stop(signal.SIGTERM)  # before the logs are read
    logs = {n: processes.output(n) for n in ("plant", "controller", "reference")}
    assert code == 0, logs
    rx, tx = (now - then for now, then in zip(_packets(b, vb), before))
    # The controller's side received every state and sent every ΔP over the veth.
    assert rx >= STEPS and tx >= STEPS, (rx, tx)

    states = json.loads(states_file.read_text())
    first = {}
    for t, q in states:
        first.setdefault(t, q)
    assert sorted(first) == [k * 1_000_000 for k in range(STEPS)]
    run = simulate(Scenario().with_parameters(plant={"duration": STEPS * 1e-3},
                                              controller={"law": "sta"}))
    q = np.array([first[k * 1_000_000] for k in range(STEPS)])
    assert np.max(np.abs(q - run.q)) <= 1e-9
