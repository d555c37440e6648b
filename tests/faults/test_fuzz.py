"""Hypothesis throws arbitrary JointState, JointTrajectory and Float64 messages (any floats,
any names, any stamps, empty and oversized arrays) and arbitrary parameter sets at the nodes
of a lockstep graph while it runs. Whatever comes, the run finishes, the plant's state stays
finite, the controller never publishes a non-finite ΔP, every message that is plainly bad is
counted as refused, and a refused parameter leaves the old value.

The examples are few in ``make test`` (derandomized, so every run tries the same ones); a
longer budget: ``PAM_ARM_FUZZ_EXAMPLES=200 make fuzz``.
"""

from __future__ import annotations

import math
import os
import struct

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pam_arm import graph
from pam_arm_analysis.loop.simulate import Scenario
from pam_arm_common.names import (
    CONTROLLER_NODE,
    DELTA_P,
    JOINT,
    JOINT_STATES,
    PLANT_NODE,
    REFERENCE,
    REFERENCE_NODE,
)
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.schema import specs
from pam_arm_sim.plant import Plant

EXAMPLES = int(os.environ.get("PAM_ARM_FUZZ_EXAMPLES", "6"))
STEPS = 600
#: Parameters the fuzzer leaves alone: ``duration`` (0 means run on, and the run must end).
SPARED = {"duration"}

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
arrays = st.lists(floats, max_size=40)
names = st.lists(st.sampled_from([JOINT, "wrist", "", "elbow "]) | st.text(max_size=4),
                 max_size=4)
stamps = st.tuples(st.integers(0, 2**31 - 1) | st.integers(0, 3),
                   st.integers(0, 999_999_999) | st.sampled_from([0, 1_000_000]))


def _stamped(msg, stamp):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    return msg


joint_states = st.builds(
    lambda n, p, v, e, stamp: _stamped(JointState(name=n, position=p, velocity=v, effort=e),
                                       stamp), names, arrays, arrays, arrays, stamps)
points = st.builds(lambda p, v, a: JointTrajectoryPoint(positions=p, velocities=v,
                                                        accelerations=a), arrays, arrays, arrays)
trajectories = st.builds(
    lambda n, pts, stamp: _stamped(JointTrajectory(joint_names=n, points=pts), stamp),
    names, st.lists(points, max_size=3), stamps)
commands = st.builds(Float64, data=floats)

NODES = (PLANT_NODE, REFERENCE_NODE, CONTROLLER_NODE)
values = (floats | st.integers(-10**6, 10**6) | st.text(max_size=8) | st.booleans()
          | st.lists(floats, max_size=4) | st.sampled_from(["csmc", "sta", "steps", "physical"]))


def _parameter_names(node_name: str) -> list[str]:
    from pam_arm_control.law import ControllerConfig
    from pam_arm_reference.trajectories import ReferenceConfig
    from pam_arm_sim.plant import PlantConfig

    config = {PLANT_NODE: PlantConfig, REFERENCE_NODE: ReferenceConfig,
              CONTROLLER_NODE: ControllerConfig}[node_name]
    return [s.name for s in specs(config) if s.name not in SPARED]


parameter_sets = st.sampled_from(NODES).flatmap(
    lambda node: st.tuples(st.just(node), st.sampled_from(_parameter_names(node)), values))
actions = st.lists(st.tuples(st.integers(0, STEPS - 1), st.one_of(
    st.tuples(st.just(JOINT_STATES), joint_states),
    st.tuples(st.just(REFERENCE), trajectories),
    st.tuples(st.just(DELTA_P), commands),
    st.tuples(st.just("parameter"), parameter_sets))), max_size=30)


def plainly_bad_state(msg: JointState) -> bool:
    """Refused by any reading of the contract: no elbow, its q or q̇ missing or not finite."""
    if JOINT not in msg.name:
        return True
    i = list(msg.name).index(JOINT)
    if len(msg.position) <= i or len(msg.velocity) <= i:
        return True
    return not (math.isfinite(msg.position[i]) and math.isfinite(msg.velocity[i]))


def plainly_bad_reference(msg: JointTrajectory) -> bool:
    if JOINT not in msg.joint_names or not msg.points:
        return True
    j = list(msg.joint_names).index(JOINT)
    p = msg.points[0]
    if len(p.positions) <= j:
        return True
    picked = [p.positions[j]] + [a[j] for a in (p.velocities, p.accelerations) if len(a) > j]
    return not all(math.isfinite(v) for v in picked)


def _set(node: Node, name: str, value) -> None:
    """Set one parameter as a client would; a refusal must leave the old value."""
    before = node.get_parameter_or(name).value  # an empty string array is "not set"
    try:
        ok = node.set_parameters([Parameter(name, value=value)])[0].successful
    except Exception:  # noqa: BLE001  (rclpy refuses a wrong type or a read-only by raising)
        ok = False
    if not ok:
        after = node.get_parameter_or(name).value
        assert after == before or (isinstance(before, float) and math.isnan(before)
                                   and math.isnan(after)), (name, value, before, after)


def _graph(context):
    scenario = Scenario.paper("sta", "sines").with_parameters(plant={"duration": STEPS * 1e-3})
    reference, controller, plant = graph.build(context, scenario.parameters())
    published = []
    send = controller._command_pub.publish
    # Every ΔP the controller publishes, as it goes out (the fuzzer's own share the topic).
    controller._command_pub.publish = lambda data: (
        published.append(struct.unpack("<d", bytes(data)[4:12])[0]), send(data))
    return (reference, controller, plant), published


@pytest.mark.timeout(600)
@settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(script=actions)
def test_the_graph_survives_what_is_thrown_at_it(context, spin_until, script):
    # An executor of its own per example: events of the last example's nodes die with it.
    executor = EventsExecutor(context=context)
    nodes, published = _graph(context)
    reference, controller, plant = nodes
    fuzzer = Node("fuzzer", context=context)
    pubs = {JOINT_STATES: fuzzer.create_publisher(JointState, JOINT_STATES, LOOP_QOS),
            REFERENCE: fuzzer.create_publisher(JointTrajectory, REFERENCE, LOOP_QOS),
            DELTA_P: fuzzer.create_publisher(Float64, DELTA_P, LOOP_QOS)}
    by_name = dict(zip(NODES, (plant, reference, controller)))
    for n in (*nodes, fuzzer):
        executor.add_node(n)
    pending = sorted(script, key=lambda a: a[0])
    bad = {"state": 0, "command": 0}

    def act() -> bool:
        while pending and pending[0][0] <= plant.plant.k:
            _, (kind, what) = pending.pop(0)
            if kind == "parameter":
                node, name, value = what
                _set(by_name[node], name, value)
                continue
            pubs[kind].publish(what)
            if kind == JOINT_STATES and plainly_bad_state(what) or \
                    kind == REFERENCE and plainly_bad_reference(what):
                bad["state"] += 1
            elif kind == DELTA_P and not Plant.accepts(what.data):
                bad["command"] += 1
        return plant.finished.done()

    try:
        assert spin_until(executor, act, timeout=120), f"stuck at step {plant.plant.k}"
        event(f"finished after {plant.plant.k} steps, exit code {plant.exit_code}")
        assert math.isfinite(plant.plant.q) and math.isfinite(plant.plant.qdot)
        assert published and all(math.isfinite(dp) for dp in published)
        # Wait for the last of what was thrown to arrive before counting.
        spin_until(executor, lambda: controller.rejected >= bad["state"]
                   and plant.plant.rejected >= bad["command"], timeout=10)
        assert controller.rejected >= bad["state"]
        assert plant.plant.rejected >= bad["command"]
    finally:
        executor.shutdown()
        for n in (*nodes, fuzzer):
            n.destroy_node()
