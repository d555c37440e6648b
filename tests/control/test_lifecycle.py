"""The controller as a managed (lifecycle) node: every transition over the standard lifecycle
services, the invalid ones refused with the state kept, autostart, and deactivation in the
middle of a run in both time modes (lockstep: the plant waits and the run resumes exactly;
realtime: the plant goes safe and leaves it on activation), with a clean restart of the law.

Everything is synchronised on what the nodes publish, log or count; nothing sleeps and
nothing asserts how long anything took.
"""

from __future__ import annotations

import numpy as np
import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rclpy.node import Node
from rclpy.parameter import Parameter

from pam_arm import graph
from pam_arm_analysis.loop.simulate import Scenario, simulate
from pam_arm_common.diagnostics import OK, WARN
from pam_arm_common.names import CONTROLLER_NODE
from pam_arm_control.controller import SlidingModeController
from pam_arm_control.law import SuperTwisting
from pam_arm_control.node import ControllerNode
from pam_arm_reference.trajectories import ReferenceConfig, make_reference
from pam_arm_sim.model import preset

DT_NS = 1_000_000  # the plant's dt, 1 ms

#: The transitions each primary state offers (rcl_lifecycle's state machine).
OFFERED = {"unconfigured": {"configure", "shutdown"},
           "inactive": {"activate", "cleanup", "shutdown"},
           "active": {"deactivate", "shutdown"},
           "finalized": set()}
ALL = ("configure", "activate", "deactivate", "cleanup", "shutdown")


class Lifecycle:
    """A node's lifecycle services, called from node ``user``, spinning ``spin(predicate)``
    until each answer comes."""

    def __init__(self, spin, user: Node, name: str = CONTROLLER_NODE):
        self.spin = spin
        # change_state first: the discovery data of a participant arrive in the order its
        # endpoints were made, so once get_state has answered, the server has matched the
        # change_state client's response reader too (an answer to an unmatched one is lost).
        self._change = user.create_client(ChangeState, f"{name}/change_state")
        self._offered = user.create_client(GetAvailableTransitions,
                                           f"{name}/get_available_transitions")
        self._get = user.create_client(GetState, f"{name}/get_state")
        clients = (self._change, self._offered, self._get)
        assert spin(lambda: all(c.service_is_ready() for c in clients), timeout=30)
        for _ in range(15):  # an answer sent before the server matched the reader is lost
            future = self._get.call_async(GetState.Request())
            if spin(future.done, timeout=2):
                return
        raise AssertionError(f"{name} never answered get_state")

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.spin(future.done, timeout=10)
        return future.result()

    def state(self) -> str:
        return self._call(self._get, GetState.Request()).current_state.label

    def offered(self) -> set[str]:
        answer = self._call(self._offered, GetAvailableTransitions.Request())
        return {d.transition.label for d in answer.available_transitions}

    def change(self, label: str = "", transition_id: int = 0) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id, label=label))
        return self._call(self._change, request).success


@pytest.fixture
def managed(context, executor, spin_until, params, make_probe):
    """``managed(**parameters)``: (controller, its Lifecycle, a probe) in the test's executor."""

    def make(**values):
        probe = make_probe()
        controller = ControllerNode(context=context, parameter_overrides=params(**values))
        user = Node("user", context=context)
        for n in (probe, controller, user):
            executor.add_node(n)
        spin = lambda predicate, timeout=30: spin_until(executor, predicate, timeout)  # noqa: E731
        return controller, Lifecycle(spin, user), probe

    return make


def check_state(controller: ControllerNode, lifecycle: Lifecycle, state: str) -> None:
    """The node is in ``state`` by its services, its flags and its /diagnostics report."""
    assert lifecycle.state() == controller.lifecycle_state == state
    assert lifecycle.offered() == OFFERED[state]
    assert controller.active == (state == "active")
    assert (controller.controller is not None) == (state in ("inactive", "active"))
    report = controller.report()
    assert report.values["lifecycle"] == state
    if state == "active":
        assert report.level == OK, report
    else:
        assert report.level == WARN and report.message.startswith(f"{state}: no delta_p")


def refused_all_but_offered(controller, lifecycle, state: str) -> None:
    """Every transition the state does not offer is refused, the state kept."""
    for label in ALL:
        if label not in OFFERED[state]:
            assert not lifecycle.change(label), (state, label)
            check_state(controller, lifecycle, state)


def test_every_transition_and_the_invalid_ones_refused(managed, spin_until, executor):
    controller, lifecycle, probe = managed(autostart=False)
    check_state(controller, lifecycle, "unconfigured")
    refused_all_but_offered(controller, lifecycle, "unconfigured")
    # By id as well: rclpy itself would raise out of the executor for one the state lacks.
    assert not lifecycle.change(transition_id=Transition.TRANSITION_ACTIVATE)
    assert not lifecycle.change("fly")
    check_state(controller, lifecycle, "unconfigured")
    assert spin_until(executor, lambda: probe.said(
        CONTROLLER_NODE, "refused transition 3", "unconfigured", "configure, shutdown"))

    # A parameter set while unconfigured is what configure builds.
    # (A gain that meets eq. 30, so that the active report is OK.)
    assert all(r.successful for r in controller.set_parameters(
        [Parameter("law", value="sta"), Parameter("sta.gain", value=3.1)]))
    assert lifecycle.change("configure")
    check_state(controller, lifecycle, "inactive")
    assert isinstance(controller.controller.law, SuperTwisting)
    refused_all_but_offered(controller, lifecycle, "inactive")
    assert lifecycle.change("activate")
    check_state(controller, lifecycle, "active")
    refused_all_but_offered(controller, lifecycle, "active")
    assert lifecycle.change("deactivate")
    check_state(controller, lifecycle, "inactive")
    assert lifecycle.change("cleanup")
    check_state(controller, lifecycle, "unconfigured")
    assert lifecycle.change(transition_id=Transition.TRANSITION_CONFIGURE)  # by id
    assert lifecycle.change("activate")
    check_state(controller, lifecycle, "active")
    assert spin_until(executor, lambda: probe.said(CONTROLLER_NODE,
                                                   "lifecycle: inactive → active"))


@pytest.mark.parametrize("start", ["unconfigured", "inactive", "active"])
def test_shutdown_from_every_primary_state(managed, start):
    controller, lifecycle, _ = managed(autostart=start == "active")
    if start == "inactive":
        assert lifecycle.change("configure")
    check_state(controller, lifecycle, start)
    assert lifecycle.change("shutdown")
    check_state(controller, lifecycle, "finalized")
    assert "restarted" in controller.report().message
    refused_all_but_offered(controller, lifecycle, "finalized")


def test_a_transition_whose_work_fails_is_said_and_leaves_it_unconfigured(
        managed, spin_until, executor):
    controller, lifecycle, probe = managed(autostart=False)

    def configure():
        raise RuntimeError("no law today")

    controller.configure = configure
    assert not lifecycle.change("configure")
    check_state(controller, lifecycle, "unconfigured")
    assert spin_until(executor, lambda: probe.said(
        CONTROLLER_NODE, "configure failed (unconfigured → inactive refused)", "no law today"))
    del controller.configure  # the node's own again: now it configures
    assert lifecycle.change("configure")
    check_state(controller, lifecycle, "inactive")


def test_autostart_is_the_default_and_read_only(context, params):
    controller = ControllerNode(context=context)
    try:
        assert controller.lifecycle_state == "active" and controller.active
        assert controller.get_parameter("autostart").value is True
        (result,) = controller.set_parameters([Parameter("autostart", value=False)])
        assert not result.successful and "read-only" in result.reason
        assert controller.lifecycle_state == "active"
    finally:
        controller.destroy_node()


# -- in a run ---------------------------------------------------------------------------------


def fresh_delta_p(answer, probe) -> float:
    """The ΔP a new controller (the paper's STA, nothing before it: dt = 0) computes for the
    state and the reference that ``answer`` answered with."""
    t_ns = round(answer.t * 1e9)
    _, q, qdot = next(s for s in probe.states if s[0] == t_ns)
    ref_ns = t_ns - round(answer.reference_age * 1e9)
    q_d, qdot_d, qddot_d = make_reference(ReferenceConfig())(ref_ns / 1e9)
    assert q_d == answer.q_d
    fresh = SlidingModeController(preset("paper"), SuperTwisting(2.0, 1.0, 0.5), 1.0)
    return fresh.update(q, qdot, q_d, qdot_d, qddot_d, 0.0)[-1]


def assert_clean_start(probe, i: int) -> None:
    """Answer ``i`` is a restarted law's first: z = 0, no mean carried over, ΔP as new."""
    first = probe.answers[i]
    assert first.law == 1.0 and first.sta_z == 0.0 and first.u_sw_mean == 0.0
    assert probe.answers[i - 1].sta_z != 0.0  # the law before had integrated
    assert first.delta_p == fresh_delta_p(first, probe)


def offline(steps: int, reset_at: int | None = None):
    """The offline STA run of ``steps`` steps, the controller reset (a fresh one) at step
    ``reset_at``."""
    def restart(i, controller, _plant):
        if i == reset_at:
            controller.reset()

    scenario = Scenario().with_parameters(plant={"duration": steps * 1e-3},
                                          controller={"law": "sta"})
    return simulate(scenario, on_step=restart)


def first_positions(probe, steps: int) -> np.ndarray:
    first = {t: q for t, q, _ in probe.states}
    return np.array([first[i * DT_NS] for i in range(steps)])


def waits_for(probe, k: int) -> bool:
    """Whether the lockstep plant has said that it waits, its peers there, for the ΔP of
    step ``k`` (and sent that state again)."""
    return bool(probe.said("pam_arm_sim", f"for the delta_p answering t = {k * 1e-3:g} s",
                           "peers are there, sending the state again"))


def test_autostart_false_the_plant_waits_until_activated(
        context, executor, make_probe, spin_until):
    steps = 2000
    nodes = graph.build(context, {"pam_arm_sim": {"mode": "lockstep", "duration": steps * 1e-3},
                                  "pam_arm_controller": {"law": "sta", "autostart": False}})
    controller, plant = nodes[1], nodes[-1]
    probe = make_probe()
    user = Node("user", context=context)
    for n in (probe, user, *nodes):
        executor.add_node(n)
    lifecycle = Lifecycle(lambda p, timeout=30: spin_until(executor, p, timeout), user)

    # The plant started, sent the state for t = 0 and waits: nothing answers it.
    assert spin_until(executor, lambda: waits_for(probe, 0), timeout=60)
    assert plant.started and plant.plant.k == 0 and not plant.finished.done()
    assert [s[0] for s in probe.states] == [0]
    assert probe.answers == [] and probe.commands == [] and controller.answered == 0
    assert lifecycle.state() == "unconfigured"

    assert lifecycle.change("configure") and lifecycle.change("activate")
    assert spin_until(executor, plant.finished.done, timeout=120)
    assert spin_until(executor, lambda: len(probe.answers) >= steps, timeout=10)
    # The run from t = 0 with a new law: the offline run, every stamp answered once.
    assert probe.answered() == [i * DT_NS for i in range(steps)]
    assert np.max(np.abs(first_positions(probe, steps) - offline(steps).q)) <= 1e-9


def test_deactivated_mid_run_in_lockstep_the_plant_waits_and_the_run_resumes_exactly(
        context, executor, second_executor, make_probe, spin_all):
    steps = 3000
    nodes = graph.build(context, {"pam_arm_sim": {"mode": "lockstep", "duration": steps * 1e-3},
                                  "pam_arm_controller": {"law": "sta"}})
    controller, plant = nodes[1], nodes[-1]
    probe = make_probe()
    user = Node("user", context=context)
    executor.add_node(plant)  # paused on its own while the others spin
    for n in (probe, user, *nodes[:-1]):
        second_executor.add_node(n)
    loop = [executor, second_executor]
    # The transitions come while the plant is paused, between two of its steps.
    lifecycle = Lifecycle(lambda p, timeout=30: spin_all([second_executor], p, timeout), user)

    assert spin_all(loop, lambda: plant.plant.k >= 1000, timeout=60)
    assert lifecycle.change("deactivate")
    n_off = controller.answered
    # The plant takes the answers sent, then waits for the state at t = n_off·dt: sends it
    # again, and nothing answers it.
    assert spin_all(loop, lambda: waits_for(probe, n_off), timeout=60)
    assert spin_all([second_executor], lambda: len(probe.answers) >= n_off, timeout=10)
    assert plant.plant.k == n_off and not plant.finished.done()
    assert controller.answered == len(probe.answers) == len(probe.commands) == n_off
    assert controller.report().values["lifecycle"] == "inactive"
    assert controller.report().level == WARN

    assert lifecycle.change("activate")
    assert spin_all(loop, plant.finished.done, timeout=120)
    assert spin_all([second_executor], lambda: len(probe.answers) >= steps, timeout=10)
    # Every stamp answered once, in order: the state the plant waited with first.
    assert probe.answered() == [i * DT_NS for i in range(steps)]
    assert probe.answered(n_off, n_off + 1) == [n_off * DT_NS]
    assert_clean_start(probe, n_off)
    # And then exactly the offline run with the controller restarted at that step.
    q = first_positions(probe, steps)
    assert np.max(np.abs(q - offline(steps, reset_at=n_off).q)) <= 1e-9
    assert np.max(np.abs(q - offline(steps).q)) > 1e-9  # the restart is visible: a real check


def test_deactivated_mid_run_in_realtime_the_plant_goes_safe_and_recovers(
        context, executor, make_probe, spin_until):
    nodes = graph.build(context, {"pam_arm_sim": {"mode": "realtime", "command_timeout": 0.1},
                                  "pam_arm_controller": {"law": "sta"}})
    controller, plant = nodes[1], nodes[-1]
    probe = make_probe()
    user = Node("user", context=context)
    for n in (probe, user, *nodes):
        executor.add_node(n)
    lifecycle = Lifecycle(lambda p, timeout=30: spin_until(executor, p, timeout), user)

    assert spin_until(executor, lambda: controller.mode == "realtime"
                      and controller.answered > 500 and plant.plant.applied != 0.0, timeout=60)
    assert not plant.safe
    assert lifecycle.change("deactivate")
    n_off = controller.answered
    assert spin_until(executor, lambda: plant.safe, timeout=10)
    k_safe = plant.plant.k
    # Safe (ΔP = 0) while the controller stays inactive, and no ΔP comes from it.
    assert spin_until(executor, lambda: plant.plant.k > k_safe + 300, timeout=10)
    assert plant.safe and plant.plant.applied == 0.0
    assert spin_until(executor, lambda: probe.said("pam_arm_sim", "safe state"), timeout=10)
    assert controller.answered == len(probe.answers) == len(probe.commands) == n_off
    assert controller.report().level == WARN

    assert lifecycle.change("activate")
    assert spin_until(executor, lambda: not plant.safe and plant.plant.applied != 0.0
                      and len(probe.answers) > n_off + 300, timeout=30)
    assert spin_until(executor, lambda: probe.said("pam_arm_sim", "leaving the safe state"),
                      timeout=10)
    assert_clean_start(probe, n_off)
    assert controller.report().values["lifecycle"] == "active"
