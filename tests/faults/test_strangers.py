"""A stranger on the graph (issue 18): another node's ΔP never drives the arm, in realtime as
in lockstep, and is named and counted."""

from __future__ import annotations

from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from pam_arm import graph
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_common.names import PLANT_STATE_FIELDS
from pam_arm_common.ros.clocks import wall_timer
from pam_arm_common.ros.qos import LOOP_QOS

COMMANDED = PLANT_STATE_FIELDS.index("delta_p_commanded")
FLOOD = 500.0  # kPa: a command the controller never gives on the paper's sines


def test_a_strangers_delta_p_in_realtime_is_refused_and_never_drives_the_arm(
        context, executor, spin_until, make_probe):
    probe = make_probe()
    scenario = Scenario.paper("sta", "sines").with_parameters(
        plant={"mode": "realtime", "duration": 60.0})
    nodes = graph.build(context, scenario.parameters())
    plant = nodes[-1]
    stranger = Node("stranger", context=context)
    flood = stranger.create_publisher(Float64, "delta_p", LOOP_QOS)
    commanded: list[float] = []  # what the plant held over each step, from its plant_state
    stranger.create_subscription(Float64MultiArray, "plant_state",
                                 lambda m: commanded.append(m.data[COMMANDED]), LOOP_QOS)
    wall_timer(stranger, 0.001, lambda: plant.started and flood.publish(Float64(data=FLOOD)))
    for n in (probe, stranger, *nodes):
        executor.add_node(n)
    assert spin_until(executor, lambda: plant.gate.refused.get("/stranger", 0) >= 300
                      and len(commanded) > 500, timeout=60)
    assert FLOOD not in commanded
    assert plant.plant.last_good != FLOOD
    assert plant.report().values["refused delta_p senders"] == 1
    assert spin_until(executor, lambda: probe.said(
        "pam_arm_sim", "realtime: delta_p from /stranger refused", "not the controller"),
        timeout=10)
    assert not probe.said("pam_arm_sim", "delta_p from /pam_arm_controller refused")
