"""The umbrella command: ``pam-arm run`` ends cleanly on Ctrl-C, ``pam-arm param`` talks to
running nodes over the standard parameter services, and the nodes start in any order."""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pytest

from pam_arm import graph
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import simulate

PAM_ARM = [sys.executable, "-m", "pam_arm.cli"]


def _param(*args) -> subprocess.CompletedProcess:
    return subprocess.run([*PAM_ARM, "param", *args, "--timeout", "20"], capture_output=True,
                          text=True, timeout=60)


@pytest.mark.subprocess
def test_param_command_on_a_running_graph_and_ctrl_c_ends_it_cleanly(processes):
    run = processes.start([*PAM_ARM, "run", "--mode", "realtime"], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    got = _param("get", "pam_arm_controller", "law")
    assert got.returncode == 0 and got.stdout.strip() == "csmc", got.stderr

    done = _param("set", "pam_arm_controller", "law", "sta")
    assert done.returncode == 0 and "law = sta" in done.stdout, done.stderr
    assert _param("get", "pam_arm_controller", "law").stdout.strip() == "sta"

    refused = _param("set", "pam_arm_controller", "sta.exponent", "0.9")
    assert refused.returncode == 2 and "sta.exponent" in refused.stderr
    assert _param("get", "pam_arm_controller", "sta.exponent").stdout.strip() == "0.5"

    # An integer is taken for a double, as users type it.
    assert _param("set", "pam_arm_controller", "csmc.gain", "2").returncode == 0
    assert _param("get", "pam_arm_controller", "csmc.gain").stdout.strip() == "2.0"

    names = _param("list", "pam_arm_reference").stdout.split()
    assert {"profile", "sines.frequencies", "steps.times", "use_sim_time"} <= set(names)
    described = _param("describe", "pam_arm_controller", "sta.exponent").stdout
    assert "range: [0, 0.5]" in described

    missing = _param("get", "no_such_node", "law")
    assert missing.returncode == 1 and "not found" in missing.stderr
    run.send_signal(signal.SIGINT)
    out, _ = run.communicate(timeout=30)
    assert run.returncode == 0, out
    assert "Traceback" not in out


@pytest.mark.subprocess
def test_nodes_start_in_any_order(executor, make_probe, processes, spin_until, lockstep):
    """The plant first, then the controller, the reference last: the run is still the
    offline one, from t = 0."""
    probe = make_probe()
    executor.add_node(probe)
    parameters = lockstep("csmc", 2.0)
    parameters["pam_arm_sim"]["wait_for"] = ["probe"]  # so that the probe sees t = 0
    reference, controller, plant = graph.commands(parameters)
    procs = [processes.start(cmd) for cmd in (plant, controller, reference)]
    assert spin_until(executor, lambda: procs[0].poll() is not None, timeout=60)
    assert procs[0].returncode == 0
    assert spin_until(executor, lambda: len(probe.states) >= 2000, timeout=10)
    run = simulate(Scenario().with_parameters(plant={"duration": 2.0}))
    q = np.array([s[1] for s in probe.states])
    assert not probe.repeats_differ
    assert len(q) == 2000 and np.max(np.abs(q - run.q)) <= 1e-9
