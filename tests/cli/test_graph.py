"""The node graph: lockstep equals the offline simulator, in one process and in three; the
law swapped while running; two arms side by side; a realtime run; the shipped parameter
files. (Bad start-up parameters: tests/faults/test_bad_parameters.py.)"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node

from pam_arm import graph
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import simulate


def offline(law: str, duration: float) -> object:
    return simulate(Scenario().with_parameters(plant={"duration": duration},
                                               controller={"law": law}))


@pytest.fixture
def run_in_process(context, executor, make_probe, spin_until):
    """``run_in_process(parameters, namespace=None)``: the graph and a probe in the test's
    executor until the plant is done; returns (plant, probe, nodes)."""

    def run(parameters, namespace=None):
        nodes = graph.build(context, parameters, namespace)
        probe = make_probe(namespace=namespace)
        for n in [probe, *nodes]:
            executor.add_node(n)
        plant = nodes[-1]
        assert spin_until(executor, lambda: plant.finished.done(), timeout=120)
        # The last answer may still be in flight to the probe.
        spin_until(executor, lambda: len(probe.answers) >= plant.plant.k, timeout=5)
        return plant, probe, nodes

    return run


@pytest.mark.parametrize("law", ["csmc", "sta"])
def test_lockstep_in_one_process_equals_offline(run_in_process, lockstep, law):
    plant, probe, _ = run_in_process(lockstep(law, 10.0))
    run = offline(law, 10.0)
    q = np.array([s[1] for s in probe.states])
    assert not probe.repeats_differ
    assert len(q) == len(run.q) == 10_000
    assert np.max(np.abs(q - run.q)) <= 1e-9
    np.testing.assert_allclose(probe.field("delta_p"), run.delta_p, rtol=0, atol=1e-9)


@pytest.mark.subprocess
def test_lockstep_as_three_processes_equals_offline(
        executor, make_probe, processes, spin_until, lockstep):
    duration = 3.0
    probe = make_probe()
    executor.add_node(probe)
    parameters = lockstep("sta", duration)
    parameters["pam_arm_sim"]["wait_for"] = ["probe"]  # discovery between processes takes time
    procs = [processes.start(c) for c in graph.commands(parameters)]
    exited = spin_until(executor, lambda: procs[-1].poll() is not None, timeout=60)
    assert exited and procs[-1].returncode == 0, (procs[-1].poll(), len(probe.states))
    assert spin_until(executor, lambda: len(probe.states) >= 3000, timeout=10), \
        sorted(set(range(0, 3_000_000_000, 1_000_000)) - {s[0] for s in probe.states})[:10]
    run = offline("sta", duration)
    q = np.array([s[1] for s in probe.states])
    assert not probe.repeats_differ
    assert [s[0] for s in probe.states] == [round(t * 1e9) for t in run.t]
    assert np.max(np.abs(q - run.q)) <= 1e-9


def test_law_swapped_mid_run_bumpless_and_bad_values_refused(
        context, executor, make_probe, remote_parameters, spin_until, lockstep):
    nodes = graph.build(context, lockstep("csmc", 8.0))
    probe = make_probe()
    user = Node("user", context=context)
    for n in [probe, user, *nodes]:
        executor.add_node(n)
    controller, plant = nodes[1], nodes[-1]
    remote = remote_parameters(user, "pam_arm_controller")

    for name, value, words in [("law", "bogus", "must be one of csmc, sta"),
                               ("surface_slope", -1.0, "surface_slope"),
                               ("sta.exponent", 0.9, "sta.exponent")]:
        (result,) = remote.set({name: value})
        assert not result.successful
        assert words in result.reason
    assert remote.get(["law", "surface_slope", "sta.exponent"]) == ["csmc", 1.0, 0.5]

    # Let the CSMC slide on the surface, then swap while the loop runs.
    assert spin_until(executor, lambda: len(probe.answers) > 3000, timeout=60)
    assert remote.set({"law": "sta"})[0].successful
    assert spin_until(executor, plant.finished.done, timeout=120)
    spin_until(executor, lambda: len(probe.answers) >= plant.plant.k, timeout=5)

    law = probe.field("law")
    j = int(np.argmax(law == 1.0))
    assert j > 3000 and np.all(law[:j] == 0.0) and np.all(law[j:] == 1.0)
    s, u_sw, z, dp, e, mean = (probe.field(k) for k in
                                ("s", "u_sw", "sta_z", "delta_p", "e", "u_sw_mean"))
    sta = controller.controller.law
    # The handover: the integral starts where the STA's output equals the CSMC's mean
    # switching term (its equivalent control) ...
    assert z[j] == pytest.approx(mean[j - 1] + sta.gain * abs(s[j - 1]) ** 0.5 * np.sign(s[j - 1]),
                                 abs=1e-12)
    # ... and from that very step the STA law (eq. 29) is in force.
    assert u_sw[j] == pytest.approx(-sta.gain * abs(s[j]) ** 0.5 * np.sign(s[j]) + z[j], abs=1e-12)
    # Bumpless: ΔP continues the CSMC's mean, the jump from its last (chattering) sample is
    # less than one flip of its relay, and the tracking error is not knocked up.
    flip = 2 * 1.0 / controller.controller.model.b  # 2k/b ≈ 103 kPa
    assert np.max(np.abs(np.diff(dp[j - 500:j]))) > 0.9 * flip  # the CSMC does chatter
    assert abs(dp[j] - dp[j - 50:j].mean()) < 0.1 * flip
    assert abs(dp[j] - dp[j - 1]) < flip
    assert np.all(np.abs(np.diff(dp[j:])) < 0.1 * flip)
    assert np.max(np.abs(e[j:j + 500])) <= 2 * np.max(np.abs(e[j - 500:j]))
    assert controller.params.config.law == "sta"


def test_two_arms_in_namespaces_do_not_cross_talk(
        context, executor, make_probe, spin_until, lockstep):
    arms = {"/arm1": "csmc", "/arm2": "sta"}
    built = {}
    for ns, law in arms.items():
        nodes = graph.build(context, lockstep(law, 2.0), namespace=ns)
        probe = make_probe(namespace=ns)
        for n in [probe, *nodes]:
            executor.add_node(n)
        built[ns] = (nodes[-1], probe)
    assert spin_until(executor, lambda: all(p.finished.done() for p, _ in built.values()),
                      timeout=120)
    for ns, law in arms.items():
        plant, probe = built[ns]
        spin_until(executor, lambda: len(probe.states) >= 2000, timeout=5)
        run = offline(law, 2.0)
        q = np.array([s[1] for s in probe.states])
        assert not probe.repeats_differ, ns
        assert len(q) == 2000, ns
        assert np.max(np.abs(q - run.q)) <= 1e-9, ns


def test_realtime_run_stays_stable_and_tracks(run_in_process):
    params = {"pam_arm_sim": {"mode": "realtime", "duration": 4.0},
              "pam_arm_controller": {"law": "sta"}}
    plant, probe, nodes = run_in_process(params)
    assert plant.plant.k == 4000
    assert np.all(np.isfinite(np.array(probe.answers)))
    e = probe.field("e")
    # From e(0) = −0.57 rad the STA slides on s = 0 (e decays like exp(−t)): well under 0.05 rad
    # after 4 s, whatever the scheduling did.
    assert abs(e[-1]) < 0.05
    assert not plant.safe


def test_shipped_parameter_files_are_the_paper_scenarios():
    from pam_arm import scenario_files

    for scenario in scenario_files.PAPER_SCENARIOS:
        assert scenario_files.path(scenario.name).read_text() == scenario_files.render(scenario)
    # And the nodes read them: a controller started with one has its values.
    path = scenario_files.path("sta_steps")
    import rclpy

    from pam_arm_control.node import ControllerNode
    from pam_arm_reference.node import ReferenceNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(path)])
    try:
        controller = ControllerNode(context=ctx)
        reference = ReferenceNode(context=ctx)
        assert controller.params.config.law == "sta"
        assert reference.params.config.profile == "steps"
        assert controller.get_parameter("use_sim_time").value is True
        controller.destroy_node()
        reference.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_switch_to_asta_with_the_differentiator_and_a_limit_mid_run(
        context, executor, make_probe, remote_parameters, spin_until, lockstep):
    # The laws beyond the paper in the graph: their parameters are declared with the
    # defaults of the schema, bad values are refused, and one set of the STA's run to the
    # ASTA, the differentiator and a limit is bumpless and gives the offline floats.
    nodes = graph.build(context, lockstep("sta", 6.0))
    probe = make_probe()
    user = Node("user", context=context)
    for n in [probe, user, *nodes]:
        executor.add_node(n)
    controller, plant = nodes[1], nodes[-1]
    remote = remote_parameters(user, "pam_arm_controller")
    new = ["csmc.boundary_layer", "delta_p_limit", "velocity_source", "differentiator.lipschitz",
           "asta.initial_gain", "asta.mu"]
    assert remote.get(new) == [0.0, 0.0, "measured", 5.0, 2.0, 0.01]
    for name, value, words in [("velocity_source", "encoder", "must be one of measured"),
                               ("delta_p_limit", -1.0, "delta_p_limit = -1.0"),
                               ("asta.mu", 0.0, "asta.mu = 0.0")]:
        (result,) = remote.set({name: value})
        assert not result.successful and words in result.reason
    assert remote.get(new) == [0.0, 0.0, "measured", 5.0, 2.0, 0.01]

    assert spin_until(executor, lambda: len(probe.answers) > 3000, timeout=60)
    change = {"law": "asta", "velocity_source": "differentiator", "delta_p_limit": 950.0}
    assert all(r.successful for r in remote.set(change, atomically=True))
    assert spin_until(executor, plant.finished.done, timeout=120)
    spin_until(executor, lambda: len(probe.answers) >= plant.plant.k, timeout=5)

    law = probe.field("law")
    j = int(np.argmax(law == 2.0))
    assert j > 3000 and np.all(law[:j] == 1.0) and np.all(law[j:] == 2.0)
    dp = probe.field("delta_p")
    # Bumpless: ΔP steps by 1.4 kPa at the switch, 0.15 % of its −902 kPa then and far from a
    # relay's 103 kPa (the new integral starts at the mean ū_sw, which lags the STA's u_sw by
    # its 50 ms filter where u_sw moves, as it does near the sines' peak).
    assert abs(dp[j] - dp[j - 1]) < 3.0
    assert np.all(np.abs(dp[j:]) <= 950.0)
    assert controller.controller.differentiator is not None
    cfg = controller.params.config
    assert (cfg.law, cfg.velocity_source, cfg.delta_p_limit) == ("asta", "differentiator", 950.0)

    def on_step(k, c, _):
        if k == j:  # the same change at the same step, offline, by the code the node calls
            assert c.configure(cfg, set(change))

    run = simulate(Scenario().with_parameters(plant={"duration": 6.0},
                                              controller={"law": "sta"}), on_step=on_step)
    np.testing.assert_allclose(dp, run.delta_p, rtol=0, atol=1e-9)
    np.testing.assert_allclose(probe.field("sta_z"), run.integral, rtol=0, atol=1e-9)
