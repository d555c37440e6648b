"""Bad messages into the plant and into the controller (issue 5, item 1): ignored with a
reason, nothing applied, counted.

Everything is synchronised on what the nodes publish, log (``/rosout``) or count; nothing
sleeps to wait for something and nothing asserts how long anything took.
"""

from __future__ import annotations

import math

from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pam_arm_common.names import JOINT_STATES, REFERENCE
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.simtime import ns_to_sec_nanosec
from pam_arm_control.controller import SlidingModeController
from pam_arm_control.law import ControllerConfig, make_law
from pam_arm_control.node import ControllerNode
from pam_arm_reference.node import ReferenceNode
from pam_arm_sim.model import preset
from pam_arm_sim.node import PlantNode
from pam_arm_sim.plant import Plant, PlantConfig

DT_NS = 1_000_000  # the plant's dt, 1 ms


def test_bad_delta_p_lockstep_refused_counted_and_last_good_held(
        context, executor, make_probe, params, scripted_controller, record_steps, spin_until):
    script = [10.0, 20.0, math.nan, math.inf, -math.inf, 1e12, -1e12, 30.0, 1e4, -25.0]
    applied_expected = [10.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 30.0, 1e4, -25.0]
    plant = PlantNode(context=context, parameter_overrides=params(
        mode="lockstep", duration=len(script) * 1e-3))
    steps = record_steps(plant)
    probe = make_probe()
    for n in (probe, plant, scripted_controller(script), ReferenceNode(context=context)):
        executor.add_node(n)
    assert spin_until(executor, plant.finished.done, timeout=30)
    assert [a for _, _, a in steps] == applied_expected
    assert plant.plant.rejected == 5
    assert spin_until(executor, lambda: probe.said("pam_arm_sim", "delta_p = nan refused",
                                                   "holding 20 kPa", "1 refused so far"),
                      timeout=10)
    # Nothing else reached the arm: its state is the one of the clean commands.
    clean = Plant.from_config(PlantConfig())
    for value in applied_expected:
        clean.step(value)
    assert (plant.plant.q, plant.plant.qdot) == (clean.q, clean.qdot)


def test_bad_delta_p_realtime_refused_and_does_not_keep_the_plant_out_of_safe_state(
        context, executor, make_probe, params, scripted_controller, record_steps, spin_until):
    # 50 good commands, then only garbage: garbage is not a command, so the watchdog fires.
    script = [25.0] * 50 + [math.nan, math.inf, 1e12, -math.inf] * 1000
    plant = PlantNode(context=context, parameter_overrides=params(mode="realtime",
                                                                  command_timeout=0.05))
    steps = record_steps(plant)
    probe = make_probe()
    for n in (probe, plant, scripted_controller(script), ReferenceNode(context=context)):
        executor.add_node(n)
    assert spin_until(executor, lambda: plant.safe, timeout=30)
    rejected_at_safe = plant.plant.rejected
    assert spin_until(executor, lambda: plant.plant.rejected > rejected_at_safe + 20, timeout=10)
    assert plant.safe  # still: garbage keeps arriving and does not count as commands
    log = list(steps)
    applied = [a for _, _, a in log]
    # The safe stretch that holds: a stall of the machine among the good commands can make an
    # earlier one, left at the next good command (as it should be), which is not checked here.
    i_safe = max(i for i, (_, safe, _) in enumerate(log) if safe and (i == 0 or not log[i - 1][1]))
    assert set(applied[:i_safe]) <= {0.0, 25.0} and 25.0 in applied[:i_safe]
    assert set(applied[i_safe:]) == {0.0}
    assert spin_until(executor, lambda: probe.said(
        "pam_arm_sim", "refused (not finite, or |ΔP| > 10000 kPa)"), timeout=10)
    assert spin_until(executor, lambda: probe.said("pam_arm_sim", "no delta_p for 0.05 s"),
                      timeout=10)


def _state(t_ns: int, names, position, velocity) -> JointState:
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=[0.0] * len(position))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_sec_nanosec(t_ns)
    return msg


def _reference(t_ns: int, names=("elbow",), points=((1.2, 0.1, -0.05),)) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(names), points=[
        JointTrajectoryPoint(positions=[p[0]] if p else [], velocities=[p[1]] if p else [],
                             accelerations=[p[2]] if p else []) for p in points])
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_sec_nanosec(t_ns)
    return msg


def test_bad_inputs_to_the_controller_ignored_with_reasons_counted_nothing_applied(
        context, executor, make_probe, params, spin_until):
    controller = ControllerNode(context=context, parameter_overrides=params(law="sta"))
    rig = Node("rig", context=context)
    states = rig.create_publisher(JointState, JOINT_STATES, LOOP_QOS)
    refs = rig.create_publisher(JointTrajectory, REFERENCE, LOOP_QOS)
    probe = make_probe()
    for n in (probe, rig, controller):
        executor.add_node(n)
    assert spin_until(executor, lambda: states.get_subscription_count() and
                      refs.get_subscription_count() and
                      probe.answer_sub.get_publisher_count(), timeout=10)

    t1, t2 = 10 * DT_NS, 11 * DT_NS
    states.publish(_state(t1, ["elbow"], [1.0], [0.0]))
    refs.publish(_reference(t1))
    assert spin_until(executor, lambda: len(probe.answers) == 1, timeout=10)

    # (message, words of its reason, whether that is said: the first of each kind of fault)
    bad_states = [
        (_state(t2, ["shoulder"], [1.0], [0.0]), "without joint 'elbow' (names ['shoulder'])",
         True),
        (_state(t2, [], [], []), "without joint 'elbow' (names [])", False),
        (_state(t2, ["elbow"], [], []), "position or velocity missing", True),
        (_state(t2, ["elbow"], [math.nan], [0.0]), "q = nan", True),
        (_state(t2, ["elbow"], [1.0], [math.inf]), "q̇ = inf", False),
        (_state(5 * DT_NS, ["elbow"], [1.0], [0.0]), "before the newest", True),
    ]
    bad_refs = [
        (_reference(t2, points=()), "reference with no points", True),
        (_reference(t2, names=("wrist",)), "reference without joint 'elbow'", True),
        (_reference(t2, points=((math.nan, 0.0, 0.0),)), "non-finite values", True),
        (_reference(t2, points=(None,)), "reference with no position", True),
    ]
    for msg, _, _ in bad_states:
        states.publish(msg)
    for msg, _, _ in bad_refs:
        refs.publish(msg)
    n_bad = len(bad_states) + len(bad_refs)
    assert spin_until(executor, lambda: controller.rejected == n_bad, timeout=10)
    states.publish(_state(t2, ["elbow"], [1.001], [0.05]))
    assert spin_until(executor, lambda: len(probe.answers) == 2, timeout=10)

    # Each kind of fault said why, once a second at most: each kind has its own throttle, so
    # one kind's flood hides no other (a second fault of a kind is counted, not said).
    said = [w for _, w, say in bad_states + bad_refs if say]
    assert spin_until(executor, lambda: all(probe.said("pam_arm_controller", "ignored", w)
                                            for w in said), timeout=10)
    for _, w, say in bad_states + bad_refs:
        if not say:
            assert not probe.said("pam_arm_controller", w), w
    # Counted in controller_state; only the two good states were answered.
    assert [a.rejected for a in probe.answers] == [0.0, float(n_bad)]
    assert spin_until(executor, lambda: len(probe.commands) == 2, timeout=10)
    assert controller.answered == 2
    # Nothing applied: the answers are those of a fresh law that saw the good input only.
    law = SlidingModeController(preset("paper"), make_law(ControllerConfig(law="sta")), 1.0)
    expected = [law.update(1.0, 0.0, 1.2, 0.1, -0.05, 0.0),
                law.update(1.001, 0.05, 1.2, 0.1, -0.05, 1e-3)]
    for answer, (e, e_dot, s, u_eq, u_sw, dp) in zip(probe.answers, expected):
        assert [getattr(answer, k) for k in ("e", "e_dot", "s", "u_eq", "u_sw", "delta_p")] == \
            [e, e_dot, s, u_eq, u_sw, dp]
    assert probe.commands == [expected[0][5], expected[1][5]]
