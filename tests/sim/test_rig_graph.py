"""The rig in the node graph: with the lag, the encoder and the noise on, a lockstep run gives
the offline floats (joint_states the measured state, plant_state the truth), and two
recorded lockstep runs give the same bytes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64MultiArray

from pam_arm import graph
from pam_arm_analysis.loop.simulate import Scenario, simulate
from pam_arm_bag import BagReader
from pam_arm_common.names import JOINT_STATES, PLANT_STATE, PLANT_STATE_FIELDS
from pam_arm_common.ros.process import run
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_sim.model import TABLE_2

RIG = {"delta_p_limit": 400.0, "pressure_time_constant": 0.02,
       "position_resolution": 2 * math.pi / 4096, "position_noise": 1e-4,
       "velocity_noise": 0.01, "noise_seed": 3}


def rig_scenario(duration: float) -> Scenario:
    # The step to 150° brought forward to 1 s: the limit of 400 kPa then binds.
    return Scenario.paper("sta", "steps").with_parameters(
        plant={"duration": duration, **RIG}, reference={"steps.times": [0.0, 1.0]})


class TruthProbe(Node):
    """Every plant_state message, decoded, with its label."""

    def __init__(self, context):
        super().__init__("truth_probe", context=context)
        self.rows: list[tuple[float, ...]] = []
        self.labels: set[str] = set()
        self.create_subscription(Float64MultiArray, PLANT_STATE, self._on, LOOP_QOS)

    def _on(self, msg: Float64MultiArray) -> None:
        self.labels.add(msg.layout.dim[0].label)
        self.rows.append(tuple(msg.data))


def test_lockstep_with_the_rig_on_gives_the_offline_floats(context, executor, make_probe,
                                                             spin_until):
    scenario = rig_scenario(2.0)
    probe, truth = make_probe(), TruthProbe(context)
    nodes = graph.build(context, scenario.parameters())
    for n in [probe, truth, *nodes]:
        executor.add_node(n)
    plant = nodes[-1]
    assert spin_until(executor, lambda: plant.finished.done(), timeout=120)
    assert spin_until(executor, lambda: len(probe.answers) >= 2000 and len(truth.rows) >= 2000,
                      timeout=10)
    offline = simulate(scenario)
    assert not probe.repeats_differ
    states = np.array(probe.states)
    # joint_states: what the sensors measured, the very floats of the offline loop.
    np.testing.assert_array_equal(states[:, 1], offline.q_measured)
    np.testing.assert_array_equal(states[:, 2], offline.qdot_measured)
    np.testing.assert_array_equal(probe.field("delta_p"), offline.delta_p)
    np.testing.assert_array_equal(probe.field("e"), offline.e)
    # plant_state: the truth, labelled, one per step.
    assert truth.labels == {",".join(PLANT_STATE_FIELDS)}
    rows = {round(r[0] * 1e9): r for r in truth.rows}
    table = np.array([rows[round(t * 1e9)] for t in offline.t])
    col = {name: table[:, i] for i, name in enumerate(PLANT_STATE_FIELDS)}
    np.testing.assert_array_equal(col["q"], offline.q)
    np.testing.assert_array_equal(col["q_dot"], offline.qdot)
    np.testing.assert_array_equal(col["delta_p_applied"], offline.acting)
    held = np.concatenate(([0.0], offline.delta_p[:-1]))  # no delay: the command of step k − 1
    np.testing.assert_array_equal(col["delta_p_commanded"], held)
    np.testing.assert_array_equal(col["saturated"], (np.abs(held) > 400.0).astype(float))
    np.testing.assert_array_equal(col["p_bicep"], TABLE_2.P0b - offline.acting)
    np.testing.assert_array_equal(col["p_tricep"], TABLE_2.P0t + offline.acting)
    # The rig did something: the clip bound, the measurement is not the truth.
    assert 0.05 < col["saturated"].mean() < 0.95
    assert np.max(np.abs(col["q"] - states[:, 1])) > 0


def _messages(bag) -> dict[str, list[bytes]]:
    with BagReader(bag) as reader:
        out: dict[str, list[bytes]] = {}
        for m in reader.messages([f"/{JOINT_STATES}", f"/{PLANT_STATE}"]):
            out.setdefault(m.topic, []).append(m.data)
    return out


@pytest.fixture(scope="module")
def two_bags(tmp_path_factory):
    scenario = rig_scenario(0.3)
    bags = []
    for i in range(2):
        bag = tmp_path_factory.mktemp("rig") / f"run{i}"
        assert run(lambda context: graph.build(context, scenario.parameters(), record=bag)) == 0
        bags.append(bag)
    return bags


def test_two_recorded_lockstep_runs_with_noise_give_the_same_bytes(two_bags):
    first, second = (_messages(b) for b in two_bags)
    assert set(first) == {"/joint_states", "/plant_state"}
    assert all(len(v) == 300 for v in first.values())
    assert first == second


def test_a_recorded_plant_state_reads_cleanly_elsewhere(two_bags):
    rows = []
    with AnyReader([two_bags[0]]) as reader:  # its typestore from the bag's own definitions
        connections = [c for c in reader.connections if c.topic == "/plant_state"]
        assert [c.msgtype for c in connections] == ["std_msgs/msg/Float64MultiArray"]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            assert msg.layout.dim[0].label == ",".join(PLANT_STATE_FIELDS)
            rows.append(msg.data)
    assert len(rows) == 300
    assert [r[0] for r in rows[:3]] == [0.0, 0.001, 0.002]
