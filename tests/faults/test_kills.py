"""A node killed mid-run and restarted (issue 5, item 1): a separate process, SIGKILL.

* the controller: in realtime the plant enters its safe state within ``command_timeout``
  and leaves it when commands return; in lockstep it waits, says which peer it waits for,
  and resumes exactly where it stopped, with a restarted STA that starts from z = 0;
* the reference: in realtime the controller holds the last reference and says it is stale,
  in lockstep the plant waits for it; both recover.

Everything is synchronised on what the nodes publish, log (``/rosout``) or count; nothing
sleeps to wait for something and nothing asserts how long anything took.
"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node

from pam_arm_analysis.loop.simulate import Scenario, simulate
from pam_arm_common.names import CONTROLLER_NODE, REFERENCE_NODE
from pam_arm_control.node import ControllerNode
from pam_arm_reference.node import ReferenceNode
from pam_arm_reference.trajectories import ReferenceConfig, make_reference
from pam_arm_sim.node import PlantNode

pytestmark = pytest.mark.subprocess

DT_NS = 1_000_000  # the plant's dt, 1 ms


def lockstep_run(steps: int, on_step=None):
    """The offline STA run of ``steps`` steps that a lockstep graph must reproduce."""
    scenario = Scenario().with_parameters(plant={"duration": steps * 1e-3},
                                          controller={"law": "sta"})
    return simulate(scenario, on_step=on_step)


def first_positions(probe, steps: int) -> np.ndarray:
    """q at every stamp 0 .. steps − 1, as first published."""
    first = {t: q for t, q, _ in probe.states}
    return np.array([first[i * DT_NS] for i in range(steps)])


# -- controller killed ------------------------------------------------------------------------


def test_controller_killed_realtime_plant_goes_safe_then_recovers(
        context, executor, second_executor, make_probe, params, start_node, kill, record_steps,
        spin_all, wait_heard_by):
    timeout = 0.1
    plant = PlantNode(context=context, parameter_overrides=params(
        mode="realtime", command_timeout=timeout))
    steps = record_steps(plant)
    reference = ReferenceNode(context=context)
    probe = make_probe()
    user = Node("user", context=context)  # made after the probe (see wait_heard_by)
    executor.add_node(plant)
    for n in (reference, probe, user):
        second_executor.add_node(n)
    loop = [executor, second_executor]
    first = start_node(CONTROLLER_NODE, "first", law="sta")

    # Running: commands arrive and are applied.
    assert spin_all(loop, lambda: plant.started and len(probe.answers) > 500, timeout=60)
    assert not plant.safe and plant.plant.applied != 0.0

    i_kill = len(steps)
    kill(first)
    assert spin_all(loop, lambda: plant.safe, timeout=10)
    k_safe = plant.plant.k
    assert spin_all(loop, lambda: probe.said("pam_arm_sim", "no delta_p for 0.1 s", "safe state"),
                    timeout=10)
    # It stays safe (ΔP = 0) while no commands come.
    assert spin_all(loop, lambda: plant.plant.k > k_safe + 300, timeout=10)
    assert plant.safe

    # The last command is held at most command_timeout (counted in steps of sim time, so
    # whatever the scheduling), then ΔP = 0 from the very step the safe state begins.
    i_safe = next(i for i in range(i_kill, len(steps)) if steps[i][1])
    held = steps[i_safe - 1][2]
    run = 0
    for _, _, applied in reversed(steps[:i_safe]):
        if applied != held:
            break
        run += 1
    assert 1 <= run <= round(timeout / 1e-3) + 1, run
    assert all(applied == 0.0 for _, safe, applied in steps[i_safe:] if safe)

    # Restart. The plant pauses until the new process has matched the probe, so that the
    # probe sees its very first answer (the dead one leaves the graph after its lease).
    assert spin_all([second_executor], lambda: probe.answer_sub.get_publisher_count() == 0,
                    timeout=30)
    n_before = len(probe.answers)
    start_node(CONTROLLER_NODE, "second", law="sta")
    wait_heard_by([second_executor], user, "pam_arm_controller")
    # The plant leaves the safe state on the first command it hears (the executor's thread)
    # and applies it at its next step (the pacer's): wait for that step, not just the flag.
    assert spin_all(loop, lambda: not steps[-1][1] and steps[-1][2] != 0.0
                    and len(probe.answers) > n_before + 300, timeout=30)
    assert spin_all(loop, lambda: probe.said("pam_arm_sim", "delta_p is back",
                                             "leaving the safe state"), timeout=10)
    assert not plant.safe
    # Commands applied again, and the restarted super-twisting law started from z = 0.
    i_back = next(i for i in range(i_safe, len(steps)) if not steps[i][1])
    assert all(not safe for _, safe, _ in steps[i_back:])
    new = probe.answers[n_before:]
    assert new[0].sta_z == 0.0
    assert new[0].law == 1.0
    assert probe.answers[n_before - 1].sta_z != 0.0  # the dead one had integrated


def test_controller_killed_lockstep_plant_waits_names_it_and_resumes_exactly(
        context, executor, second_executor, make_probe, params, start_node, kill, spin_all,
        wait_heard_by):
    steps_total = 3000
    plant = PlantNode(context=context, parameter_overrides=params(
        mode="lockstep", duration=steps_total * 1e-3))
    reference = ReferenceNode(context=context)
    probe = make_probe()
    user = Node("user", context=context)  # made after the probe (see wait_heard_by)
    executor.add_node(plant)  # paused on its own while the others spin
    for n in (reference, probe, user):
        second_executor.add_node(n)
    loop = [executor, second_executor]
    first = start_node(CONTROLLER_NODE, "first", law="sta")

    assert spin_all(loop, lambda: plant.plant.k >= 1000, timeout=60)
    # Hold the plant between two steps: it has published the state for t_k; let the
    # controller answer it, then kill the controller while it waits for the next state.
    k = plant.plant.k
    assert spin_all([second_executor], lambda: probe.answered(-1) == [k * DT_NS], timeout=10)
    kill(first)
    n_first = len(probe.answers)

    # The plant takes the answer already sent, then waits, and says for whom.
    assert spin_all(loop, lambda: probe.said("pam_arm_sim", "missing", "(the controller)"),
                    timeout=30)
    k_wait = plant.plant.k
    assert k_wait in (k, k + 1)  # k + 1 unless the killed process's last ΔP was lost
    waiting = probe.said("pam_arm_sim", "missing", "(the controller)")[-1]
    assert f"answering t = {k_wait * 1e-3:g} s" in waiting
    # (The probe subscribes joint_states too, so only the missing ΔP publisher is named.)
    assert "missing a /delta_p publisher (the controller)" in waiting
    assert not plant.finished.done()

    # Restart; the plant stays paused until the new process has matched the probe.
    assert spin_all([second_executor], lambda: probe.answer_sub.get_publisher_count() == 0,
                    timeout=30)
    start_node(CONTROLLER_NODE, "second", law="sta")
    wait_heard_by([second_executor], user, "pam_arm_controller")
    assert spin_all(loop, plant.finished.done, timeout=60)
    last = (steps_total - 1) * DT_NS
    assert spin_all([second_executor], lambda: probe.answered(-1) == [last], timeout=10)

    # Exactly where it stopped: every stamp answered once, in order, the second process
    # taking over at the stamp the plant waited with.
    old = probe.answered(0, n_first)
    new = probe.answered(n_first)
    assert new[0] == k_wait * DT_NS
    assert [s for s in old if s < new[0]] + new == [i * DT_NS for i in range(steps_total)]
    stamps = [s[0] for s in probe.received]
    assert sorted(set(stamps)) == [i * DT_NS for i in range(steps_total)]
    assert all(b >= a for a, b in zip(stamps, stamps[1:]))  # repeats only, never back
    # A clean restart: z = 0 at the first answer of the new process (the old one had
    # integrated), and then exactly the offline run with the controller reset at k_wait.
    assert probe.answers[n_first].sta_z == 0.0
    assert probe.answers[n_first - 1].sta_z != 0.0

    def restart(i, controller, _plant):
        if i == k_wait:
            controller.reset()

    q = first_positions(probe, steps_total)
    assert np.max(np.abs(q - lockstep_run(steps_total, on_step=restart).q)) <= 1e-9
    # The reset is visible: a real check.
    assert np.max(np.abs(q - lockstep_run(steps_total).q)) > 1e-9


# -- reference lost ---------------------------------------------------------------------------


def test_reference_lost_realtime_controller_holds_it_warns_and_recovers(
        context, executor, make_probe, params, start_node, kill, record_steps, spin_until):
    # A command_timeout far above the default 0.1 s: what is checked is that the controller
    # goes on commanding while its reference is lost, not the scheduling of a loaded machine
    # (a 0.1 s gap in this process's executor would put the plant in its safe state).
    plant = PlantNode(context=context, parameter_overrides=params(mode="realtime",
                                                                  command_timeout=1.0))
    steps = record_steps(plant)
    controller = ControllerNode(context=context, parameter_overrides=params(law="sta"))
    probe = make_probe()
    for n in (probe, plant, controller):
        executor.add_node(n)
    timeout = controller.params.config.reference_timeout
    first = start_node(REFERENCE_NODE, "first")

    assert spin_until(executor, lambda: len(probe.answers) > 300, timeout=60)

    kill(first)
    n_lost, i_lost, logs_lost = len(probe.answers), len(steps), len(probe.logs)
    assert spin_until(executor, lambda: any(a.reference_age > 3 * timeout
                                            for a in probe.answers[n_lost:])
                      and probe.said("pam_arm_controller", "reference is stale"), timeout=30)
    # The last reference held: one q_d for every answer from then on (all of them stale).
    i = next(i for i in range(n_lost, len(probe.answers))
             if probe.answers[i].reference_age > 3 * timeout)
    held = probe.answers[i:]
    assert all(a.reference_age > timeout for a in held)
    assert len({a.q_d for a in held}) == 1
    assert {round((a.t - a.reference_age) * 1e9) for a in held} == \
        {round((held[0].t - held[0].reference_age) * 1e9)}  # one stamp: the last reference

    start_node(REFERENCE_NODE, "second")
    n_back = len(probe.answers)
    assert spin_until(executor, lambda: sum(a.reference_age <= timeout
                                            for a in probe.answers[n_back:]) > 200, timeout=30)
    assert spin_until(executor, lambda: probe.said("pam_arm_controller", "reference fresh again"),
                      timeout=10)
    trajectory = make_reference(ReferenceConfig())
    recovered = [a for a in probe.answers[n_back:] if a.reference_age <= timeout]
    for a in recovered[-50:]:
        assert a.q_d == trajectory(round((a.t - a.reference_age) * 1e9) / 1e9)[0]
    # Nobody else noticed: the plant was commanded all along, never in its safe state from
    # the loss to the recovery. (At the very start it may have been: the first reference can
    # take longer than command_timeout to reach the controller; ΔP is 0 then either way.)
    assert not any(safe for _, safe, _ in steps[i_lost:])
    assert not [m for n, _, m in probe.logs[logs_lost:] if n == "pam_arm_sim" and "safe" in m]


def test_reference_lost_lockstep_plant_waits_names_it_and_resumes_exactly(
        context, executor, make_probe, params, start_node, kill, spin_until):
    steps_total = 2500
    plant = PlantNode(context=context, parameter_overrides=params(
        mode="lockstep", duration=steps_total * 1e-3))
    controller = ControllerNode(context=context, parameter_overrides=params(law="sta"))
    probe = make_probe()
    for n in (probe, plant, controller):
        executor.add_node(n)
    first = start_node(REFERENCE_NODE, "first")
    assert spin_until(executor, lambda: plant.plant.k >= 1000, timeout=60)
    kill(first)  # wherever it was: the reference is a function of the time it is asked for
    assert spin_until(executor, lambda: probe.said("pam_arm_sim", "missing",
                                                   "a /reference publisher (the reference node)")
                      and probe.said("pam_arm_controller", "waits for its reference"),
                      timeout=30)
    k_wait = plant.plant.k
    assert f"answering t = {k_wait * 1e-3:g} s" in probe.said("pam_arm_sim", "missing")[-1]
    assert not plant.finished.done()

    start_node(REFERENCE_NODE, "second")
    assert spin_until(executor, plant.finished.done, timeout=60)
    last = (steps_total - 1) * DT_NS
    assert spin_until(executor, lambda: probe.answered(-1) == [last], timeout=10)
    assert probe.answered() == [i * DT_NS for i in range(steps_total)]
    assert plant.plant.k == steps_total
    # So the interrupted run is the uninterrupted one, to the last bit.
    q = first_positions(probe, steps_total)
    assert np.max(np.abs(q - lockstep_run(steps_total).q)) <= 1e-9
