"""/diagnostics: each node says how it is doing, with the levels diagnostic_updater uses,
and turns yellow or red when the loop is made late or stops; `pam-arm status` prints it."""

from __future__ import annotations

import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from pam_arm import graph
from pam_arm_analysis.loop.simulate import Scenario
from pam_arm_common.diagnostics import DIAGNOSTICS, OK, WARN
from pam_arm_reference.node import ReferenceNode
from pam_arm_sim.node import PlantNode


def _heard(context, executor):
    listener = Node("listener", context=context)
    heard: dict = {}
    listener.create_subscription(DiagnosticArray, DIAGNOSTICS, lambda m: heard.update(
        {s.name: s for s in m.status}), 10)
    executor.add_node(listener)
    return heard


def test_a_finished_lockstep_run_is_ok_and_every_node_says_so(context, executor, spin_until,
                                                             tmp_path):
    scenario = Scenario.paper("csmc", "sines").with_parameters(plant={"duration": 0.5})
    nodes = graph.build(context, scenario.parameters(), record=tmp_path / "bag")
    heard = _heard(context, executor)
    for n in nodes:
        executor.add_node(n)
    recorder, reference, controller, plant = nodes
    assert spin_until(executor, plant.finished.done, timeout=60)
    names = {"pam_arm_sim: loop", "pam_arm_controller: control", "pam_arm_recorder: recording"}
    assert spin_until(executor, lambda: names <= set(heard), timeout=10), set(heard)
    loop = plant.report()
    assert loop.level == OK and loop.message == "done" and loop.values["safe state"] is False
    control = controller.report()
    assert control.level == OK and control.values["law"] == "csmc"
    assert control.values["answered"] == 500 and control.values["mode"] == "lockstep"
    recording = recorder.report()
    assert recording.level == OK and recording.values["messages written"] > 2500
    values = {kv.key: kv.value for kv in heard["pam_arm_recorder: recording"].values}
    assert values["drops on loop topics"] == "0"


def test_the_paper_sta_warns_that_eq30_fails(context):
    from rclpy.parameter import Parameter

    from pam_arm_control.node import ControllerNode

    controller = ControllerNode(context=context,
                                parameter_overrides=[Parameter("law", value="sta")])
    try:
        report = controller.report()
        assert report.level == WARN and "eq. 30" in report.message
        assert report.values["eq. 30"] == "fails"
        controller.set_parameters([Parameter("sta.gain", value=3.1)])  # λ ≥ 3.009 meets it
        assert controller.report().level == OK
    finally:
        controller.destroy_node()


def test_a_stalled_controller_turns_the_plant_yellow(context, executor, spin_until,
                                                     params, scripted_controller):
    # Lockstep: no answer → the loop waits (WARN). Realtime: its clock starts at the
    # controller's first ΔP, so a controller that never answers holds it at t = 0 (WARN), not
    # in the safe state; a ΔP that stops once flowing is the safe state (test_kills).
    plant = PlantNode(context=context, parameter_overrides=params(mode="lockstep"))
    for n in (plant, scripted_controller([1.0] * 100), ReferenceNode(context=context)):
        executor.add_node(n)
    assert spin_until(executor, lambda: plant.plant.k >= 100, timeout=30)
    plant.report()  # the period so far
    stalled = plant.plant.k
    assert spin_until(executor, lambda: plant.report().level == WARN, timeout=10)
    assert plant.plant.k == stalled
    assert "waiting for the delta_p answering" in plant.report().message

    realtime = PlantNode("realtime_plant", context=context,
                         parameter_overrides=params(mode="realtime"))
    executor.add_node(realtime)
    assert spin_until(executor, lambda: realtime.started, timeout=30)
    realtime.report()  # the period so far
    assert spin_until(executor, lambda: realtime.report().level == WARN, timeout=10)
    assert realtime.report().message == "realtime: waiting for the delta_p answering t = 0 s"
    assert realtime.plant.k == 0 and not realtime.safe


def test_pam_arm_status_prints_every_node_once(context, executor, spin_until, processes):
    nodes = graph.build(context, Scenario.paper("sta", "sines").with_parameters(
        plant={"duration": 1000.0}).parameters())
    for n in nodes:
        executor.add_node(n)
    status = processes.start([sys.executable, "-m", "pam_arm.cli", "status", "--listen", "60"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert spin_until(executor, lambda: status.poll() is not None, timeout=60)
    out = status.stdout.read()
    assert status.returncode == 0, out
    assert "[WARN] pam_arm_controller: control — eq. 30's sufficient conditions fail" in out
    assert "[OK] pam_arm_sim: loop" in out and "    steps/s: " in out


def test_two_arms_two_entries_every_node_in_sim_time_and_status_waits_for_all(
        context, executor, spin_until):
    from pam_arm.status import StatusNode
    from pam_arm_common.simtime import stamp_to_ns

    parameters = Scenario.paper("csmc", "sines").with_parameters(
        plant={"duration": 1000.0}).parameters()
    nodes = graph.build(context, parameters) + graph.build(context, parameters, "/arm2")
    stamps: dict = {}
    listener = Node("listener", context=context)
    listener.create_subscription(DiagnosticArray, DIAGNOSTICS, lambda m: stamps.update(
        {s.name: stamp_to_ns(m.header.stamp) for s in m.status}), 10)
    status = StatusNode(listen=600.0, context=context)  # ends once every node is heard
    for n in [*nodes, listener, status]:
        executor.add_node(n)
    assert spin_until(executor, status.finished.done, timeout=60)
    tasks = {"pam_arm_sim: loop", "pam_arm_reference: reference", "pam_arm_controller: control"}
    assert set(status.statuses) == tasks | {f"arm2/{t}" for t in tasks}
    assert status.exit_code == 0 and not status.unheard()
    assert spin_until(executor, lambda: set(status.statuses) <= set(stamps), timeout=10)
    # Sim time: the runs are far from a day long; a wall-time stamp is decades away.
    assert all(0 <= t < 86_400 * 10**9 for t in stamps.values()), stamps
