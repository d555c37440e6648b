"""The bridge as a Foxglove client sees it: serverInfo, advertise with the full ros2msg
schemas, message data that decodes to the plant's states, parameters got and set."""

from __future__ import annotations

import pytest
from rosbags.typesys import Stores, get_typestore

from pam_arm_common.msgdefs import message_definition
from pam_arm_common.simtime import stamp_to_ns

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
LOOP_TOPICS = {"/joint_states": "sensor_msgs/msg/JointState", "/reference":
               "trajectory_msgs/msg/JointTrajectory", "/delta_p": "std_msgs/msg/Float64",
               "/controller_state": "std_msgs/msg/Float64MultiArray",
               "/clock": "rosgraph_msgs/msg/Clock", "/arm_markers":
               "visualization_msgs/msg/MarkerArray"}


def test_server_info_and_every_topic_advertised(live, client):
    g = live()
    c = client(g.bridge.port)
    assert c.ws.subprotocol == "foxglove.sdk.v1"  # foxglove-sdk 0.30, the contract
    c.pump(lambda: c.ops("serverInfo") and set(LOOP_TOPICS) <= set(c.channels))
    info = c.ops("serverInfo")[0]
    assert {"parameters", "parametersSubscribe", "time"} <= set(info["capabilities"])
    assert info["supportedEncodings"] == ["cdr"]
    for topic, type_name in LOOP_TOPICS.items():
        channel = c.channels[topic]
        assert (channel["encoding"], channel["schemaName"]) == ("cdr", type_name)
        assert (channel["schemaEncoding"], channel["schema"]) == message_definition(type_name)


def test_joint_states_decode_to_the_plants_states(live, client):
    g = live()
    c = client(g.bridge.port)
    sub = c.subscribe("/joint_states")
    c.pump(lambda: len([d for d in c.data if d[0] == sub]) >= 5)
    states = {t: (q, qd) for t, q, qd in g.probe.states}
    checked = 0
    for s, log_time, payload in c.data:
        assert s == sub
        msg = TYPESTORE.deserialize_cdr(payload, "sensor_msgs/msg/JointState")
        assert list(msg.name) == ["elbow"]
        t = stamp_to_ns(msg.header.stamp)
        if t in states:  # the probe has the same state, the very same floats
            assert (msg.position[0], msg.velocity[0]) == states[t]
            checked += 1
        # Stamped on sim time: the bridge's clock at receipt, the /clock of that step (a
        # wall-clock stamp would be decades away).
        assert abs(log_time - t) < 100_000_000
    assert checked >= 1
    assert c.pump(lambda: c.times), "no Time message although the graph runs on /clock"


def test_forwarding_is_decimated(live, client):
    g = live(topic_rates=["/joint_states=0"], max_rate=5.0)
    c = client(g.bridge.port)
    every = c.subscribe("/joint_states")
    few = c.subscribe("/controller_state")
    c.pump(lambda: len([d for d in c.data if d[0] == every]) >= 200)
    stamps = sorted(stamp_to_ns(TYPESTORE.deserialize_cdr(p, "sensor_msgs/msg/JointState")
                                .header.stamp) for s, _, p in c.data if s == every)
    # Without a limit the plant's consecutive steps come through (dt = 1 ms apart).
    assert min(b - a for a, b in zip(stamps, stamps[1:])) == 1_000_000
    # At 5 Hz of wall time the controller's 1 kHz answers are mostly left out.
    assert 1 <= len([d for d in c.data if d[0] == few]) < len(stamps) / 10


def test_parameters_get_set_and_refusal(live, client):
    g = live()
    c = client(g.bridge.port)
    law = "/pam_arm_controller.law"
    c.pump(lambda: c.parameters([law]).get(law) == "csmc")
    everything = c.parameters([])
    assert everything["/pam_arm_sim.mode"] == "lockstep"
    assert everything["/pam_arm_controller.sta.exponent"] == 0.5
    c.send("setParameters", parameters=[{"name": law, "value": "sta"}], id="set-law")
    c.pump(lambda: c.parameters([law]).get(law) == "sta")
    controller = g.node("pam_arm_controller")
    assert controller.params.config.law == "sta"
    c.send("setParameters", parameters=[{"name": "/pam_arm_controller.sta.exponent",
                                         "value": 0.9}], id="bad")
    c.pump(lambda: c.ops("status", level=2))
    reason = c.ops("status", level=2)[0]["message"]
    assert "sta.exponent" in reason and "0.9" in reason
    assert controller.params.config.sta_exponent == 0.5
    assert c.parameters(["/pam_arm_controller.sta.exponent"]) == {
        "/pam_arm_controller.sta.exponent": 0.5}


@pytest.mark.parametrize("name", ["pam_arm_controller.law", "/no_such_node.x"])
def test_a_set_that_cannot_be_made_says_why(live, client, name):
    g = live()
    c = client(g.bridge.port)
    c.send("setParameters", parameters=[{"name": name, "value": 1}])
    c.pump(lambda: c.ops("status", level=2))
    assert name.split(".")[0].lstrip("/") in c.ops("status", level=2)[0]["message"]
