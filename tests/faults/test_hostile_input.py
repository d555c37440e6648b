"""Inputs that once stalled or crashed the loop: each is refused with a reason and counted,
and the run goes on as if it had never come; a start value the plant cannot integrate is
refused at start-up."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pam_arm import graph
from pam_arm_analysis.loop.simulate import Scenario, simulate
from pam_arm_common.names import JOINT, PLANT_NODE
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_control.node import ControllerNode
from pam_arm_reference.trajectories import ReferenceConfig
from pam_arm_sim.model import Model, preset
from pam_arm_sim.node import PlantNode
from pam_arm_sim.plant import Plant, PlantConfig, StateOutOfRange

STEPS = 1500
SCENARIO = Scenario.paper("sta", "sines").with_parameters(plant={"duration": STEPS * 1e-3})


def _state(t_ns: int, q: float = 1.0, qdot: float = 0.0) -> JointState:
    msg = JointState(name=[JOINT], position=[q], velocity=[qdot], effort=[0.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def _reference(t_ns: int, q_d: float = 1.0) -> JointTrajectory:
    msg = JointTrajectory(joint_names=[JOINT], points=[JointTrajectoryPoint(
        positions=[q_d], velocities=[0.0], accelerations=[0.0])])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def run_with_intruder(context, executor, spin_until, message, at_steps=(500,),
                      topic: str = "joint_states", others=()):
    """The lockstep graph in this process (with the nodes ``others``), and ``message`` on
    ``topic`` from another node once the plant is at each of ``at_steps`` (a step given n
    times: n messages at once). Returns (plant node, controller node)."""
    nodes = graph.build(context, SCENARIO.parameters())
    intruder = Node("intruder", context=context)
    pub = intruder.create_publisher(type(message), topic, LOOP_QOS)
    for n in (intruder, *others, *nodes):
        executor.add_node(n)
    plant, controller = nodes[-1], nodes[1]
    pending = sorted(at_steps)

    def progress():
        while pending and plant.plant.k >= pending[0]:
            pending.pop(0)
            pub.publish(message)
        return plant.finished.done()

    assert spin_until(executor, progress, timeout=120)
    return plant, controller


def offline_final_state():
    run = simulate(SCENARIO, steps=STEPS + 1)
    return run.q[STEPS], run.qdot[STEPS]


#: Refused for being between the plant's stamps, or behind them if the plant was past it when
#: the stray came (where the plant is then is the scheduler's).
_OFF_GRID = ("no reference for it", "before the newest")


@pytest.mark.parametrize("stamp_ns, why", [
    (10**15, ("ahead of this node's clock",)),  # 11.6 days ahead: once poisoned every later state
    (0, ("before the newest",)),                # once reset the controller mid-run
    # Just ahead of the plant, within the clock's tolerance: it waits in stamp order, and is
    # dropped once the plant's state after it has its reference (it once deadlocked the run).
    (500 * 1_000_000 + 1_500_000, _OFF_GRID),
    # Between the plant's stamps: no reference comes for it; waiting, it once held up the
    # plant's next state for ever.
    (500 * 1_000_000 + 500_000, _OFF_GRID),
])
def test_a_stray_state_is_refused_and_the_run_is_the_offline_one(context, executor, spin_until,
                                                                 stamp_ns, why):
    plant, controller = run_with_intruder(context, executor, spin_until, _state(stamp_ns, q=2.0))
    assert plant.plant.k == STEPS and controller.answered == STEPS
    assert controller.rejected == 1
    assert any(w in controller.last_refusal for w in why), controller.last_refusal
    q, qdot = offline_final_state()
    assert plant.plant.q == q and plant.plant.qdot == qdot


def test_a_new_run_is_told_by_the_clock_going_back(context, executor, spin_until):
    # Two plants one after the other through the same controller: the second one's clock
    # starts at 0 again, and the controller starts clean, as a new controller would.
    reference, controller, plant = graph.build(context, SCENARIO.parameters())
    finals = []
    for run in range(2):
        if run:
            plant = PlantNode(context=context, parameter_overrides=graph._overrides(
                SCENARIO.parameters()[PLANT_NODE]))
        for n in (reference, controller, plant):
            if n not in executor.get_nodes():
                executor.add_node(n)
        assert spin_until(executor, lambda: plant.finished.done(), timeout=120)
        finals.append((plant.plant.q, plant.plant.qdot))
        executor.remove_node(plant)
        plant.destroy_node()
    assert finals[0] == finals[1] == offline_final_state()
    assert controller.answered == 2 * STEPS


def test_a_non_finite_delta_p_is_not_published_and_the_law_state_is_kept(context, executor,
                                                                          spin_until):
    controller = ControllerNode(context=context, parameter_overrides=[])
    probe = Node("probe", context=context)
    got = []
    probe.create_subscription(Float64, "delta_p", lambda m: got.append(m.data), LOOP_QOS)
    states = probe.create_publisher(JointState, "joint_states", LOOP_QOS)
    refs = probe.create_publisher(JointTrajectory, "reference", LOOP_QOS)
    for n in (controller, probe):
        executor.add_node(n)
    assert spin_until(executor, lambda: states.get_subscription_count() and
                      refs.get_subscription_count()
                      and controller._command_pub.get_subscription_count(),
                      timeout=10)
    refs.publish(_reference(0))
    refs.publish(_reference(1_000_000))
    states.publish(_state(0, q=1.0))
    assert spin_until(executor, lambda: len(got) == 1, timeout=10)
    saved = controller.controller.snapshot()[1:]
    # A finite state whose f0 overflows: the ΔP would be ±inf or NaN.
    states.publish(_state(1_000_000, q=1e200, qdot=1e200))
    assert spin_until(executor, lambda: len(got) == 2, timeout=10)
    assert got[1] == got[0] and math.isfinite(got[1])
    assert controller.rejected == 1
    assert controller.controller.snapshot()[1:] == saved


@pytest.mark.parametrize("values, message", [
    ({"initial_position": 1e120}, r"initial_position = 1e\+120: must be finite and >= -10"),
    ({"initial_velocity": 1e110}, r"initial_velocity = 1e\+110: must be finite and >= -100"),
    ({"initial_position": 1e6}, r"initial_position = 1000000\.0: must be finite"),
    ({"duration": 0.0004}, r"duration = 0\.0004: must be 0 \(run on\) or at least one step"),
])
def test_start_values_the_plant_cannot_integrate_are_refused(values, message):
    with pytest.raises(ValueError, match=message):
        PlantConfig(**values)


def test_a_node_given_them_ends_with_one_error_line_and_code_2(capfd):
    from pam_arm_sim.node import main

    code = main(["--ros-args", "-p", "initial_position:=1e120"])
    out, err = capfd.readouterr()
    lines = [line for line in (out + err).splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert "initial_position" in lines[0]


def test_a_step_of_no_nanoseconds_is_refused():
    with pytest.raises(ValueError, match=r"dt = 1e-10: must be at least 1 ns"):
        Plant(preset("paper"), dt=1e-10)


def unstable() -> Model:
    """The paper's model with its cubic stiffness δ1 q³ pushing away instead of back: q runs
    off in finite time, as an integration that has gone wrong would."""
    m = preset("paper")
    flip = lambda col: (-1000.0 * col[0],) + col[1:]  # noqa: E731
    return dataclasses.replace(m, positive=flip(m.positive), negative=flip(m.negative))


def test_a_state_that_leaves_every_physical_range_stops_the_plant():
    plant = Plant(unstable(), q0=5.0)
    with pytest.raises(StateOutOfRange, match=r"left the physical range at t = .* s: q = "):
        for _ in range(100_000):
            plant.step(0.0)
    assert abs(plant.q) > 1e3 or abs(plant.qdot) > 1e5
    assert math.isfinite(plant.q) and math.isfinite(plant.qdot)  # stopped before overflow


def test_the_plant_node_ends_such_a_run_with_an_error(context, executor, spin_until):
    nodes = graph.build(context, Scenario.paper("csmc", "sines").with_parameters(
        plant={"duration": 100.0, "initial_position": 5.0}).parameters())
    plant = nodes[-1]
    plant.plant.set_model(unstable())
    for n in nodes:
        executor.add_node(n)
    assert spin_until(executor, lambda: plant.finished.done(), timeout=120)
    assert plant.exit_code == 1 and plant.plant.k < 100_000


def test_a_reference_that_would_overflow_is_refused():
    with pytest.raises(ValueError, match=r"sines\.frequencies = \[1e\+300\]: too large"):
        ReferenceConfig(sines_frequencies=[1e300])
    assert np.isfinite(ReferenceConfig(sines_frequencies=[400.0]).sines_frequencies).all()


def test_a_retune_that_comes_to_meet_eq30_is_applied_and_said(context):
    # Found by the fuzz test: the check logged at WARN, then at INFO from one call site, which
    # rclpy's logger refuses by raising, out of the parameter callback, after the value was set.
    controller = ControllerNode(context=context,
                                parameter_overrides=[Parameter("law", value="sta")])
    try:
        for value in (5.0, 1.0, 5.0):  # with λ = 2, W = 1 breaks eq. 30 and W = 5 meets it
            result = controller.set_parameters([Parameter("sta.integral_gain", value=value)])[0]
            assert result.successful and controller.controller.law.integral_gain == value
    finally:
        controller.destroy_node()


def test_a_second_publisher_of_delta_p_in_lockstep_is_refused_and_the_run_is_the_offline_one(
        context, executor, spin_until, make_probe):
    # Each ΔP is a step: the intruder's, had they been taken, would have added steps.
    probe = make_probe()
    at_steps = (500, 501, 900, 900, 900, 1499)
    plant, controller = run_with_intruder(context, executor, spin_until, Float64(data=123.0),
                                          at_steps, topic="delta_p", others=(probe,))
    assert plant.plant.k == STEPS and controller.answered == STEPS
    q, qdot = offline_final_state()
    assert plant.plant.q == q and plant.plant.qdot == qdot
    assert plant.gate.refused == {"/intruder": len(at_steps)}
    assert plant.plant.rejected == len(at_steps)
    assert plant.report().values["refused delta_p senders"] == 1
    assert spin_until(executor, lambda: probe.said(
        "pam_arm_sim", "delta_p from /intruder refused", "not the controller"), timeout=10)
    assert not probe.said("pam_arm_sim", "delta_p from /pam_arm_controller")


def run_clean(executor, spin_until, nodes) -> None:
    """Run the lockstep graph ``nodes`` (the plant last) to its end: nothing refused, and the
    run the offline one."""
    plant = nodes[-1]
    for n in nodes:
        executor.add_node(n)
    assert spin_until(executor, lambda: plant.finished.done(), timeout=120)
    assert plant.plant.k == STEPS and plant.plant.rejected == 0 and plant.gate.refused == {}
    assert (plant.plant.q, plant.plant.qdot) == offline_final_state()


def test_a_delta_p_whose_sender_the_graph_does_not_show_yet_waits_for_it(context, executor,
                                                                        spin_until):
    # Discovery can lag a message (a restarted controller's first answer): the plant's first
    # three looks at the graph, once the run is on, do not show the controller.
    nodes = graph.build(context, SCENARIO.parameters())
    plant = nodes[-1]
    shows, hidden = plant._delta_p_senders, []

    def lagging():
        if plant.started and len(hidden) < 3:
            hidden.append(plant.plant.k)
            return {}
        return shows()

    plant._delta_p_senders = lagging
    run_clean(executor, spin_until, nodes)
    assert hidden == [0, 0, 0]  # the first answer waited through three looks


def test_a_controller_whose_subscription_the_graph_does_not_show_yet_is_not_refused(
        context, executor, spin_until):
    # Its publisher shows, its joint_states subscription not yet (each endpoint comes on the
    # graph by itself): while the graph shows fewer readers than are matched, its ΔP waits.
    nodes = graph.build(context, SCENARIO.parameters())
    plant = nodes[-1]
    shows, hidden = plant.get_subscriptions_info_by_topic, []

    def lagging(topic):
        infos = shows(topic)
        if plant.started and topic == plant._state_pub.topic_name and len(hidden) < 3:
            hidden.append(plant.plant.k)
            return [i for i in infos if i.node_name != "pam_arm_controller"]
        return infos

    plant.get_subscriptions_info_by_topic = lagging
    run_clean(executor, spin_until, nodes)
    assert hidden == [0, 0, 0]  # the first answer waited through three looks


def test_a_look_at_the_graph_before_the_run_does_not_refuse_the_controller_for_ever(
        context, executor, spin_until):
    # Before the run the plant names every 2 s the nodes that are not controllers. One look
    # at the graph fell between the controller's publisher and its subscription coming on it
    # (it makes them in that order); that verdict was kept, and the controller's first answer
    # was refused for ever.
    nodes = graph.build(context, SCENARIO.parameters())
    plant = nodes[-1]
    assert spin_until(executor, lambda: plant._delta_p_senders())  # nothing spun: not started
    shows = plant._delta_p_senders
    plant._delta_p_senders = lambda: {g: (node, False) for g, (node, _) in shows().items()}
    assert plant._not_controllers() == ["/pam_arm_controller"]  # the moment's look
    plant._delta_p_senders = shows
    run_clean(executor, spin_until, nodes)


def test_a_second_publisher_of_delta_p_in_lockstep_is_named(context, executor, spin_until,
                                                            make_probe):
    # Named before it sends anything, as the one to stop.
    probe = make_probe()
    nodes = graph.build(context, Scenario.paper("csmc", "sines").with_parameters(
        plant={"duration": 1000.0}).parameters())
    intruder = Node("intruder", context=context)
    intruder.create_publisher(Float64, "delta_p", LOOP_QOS)
    for n in (probe, intruder, *nodes):
        executor.add_node(n)
    assert spin_until(executor, lambda: probe.said(
        "pam_arm_sim", "/intruder publish(es) on /delta_p but take(s) no states",
        "its messages are refused"), timeout=30)
    assert not probe.said("pam_arm_sim", "/pam_arm_controller publish")
