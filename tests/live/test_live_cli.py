"""``pam-arm run --live``: the graph with the bridge, in one process and as processes."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from pam_arm import graph
from pam_arm.cli import parser
from pam_arm_common.names import BRIDGE_NODE
from pam_arm_common.ros.process import StartupError
from pam_arm_live.bridge import BridgeNode


def test_run_live_starts_the_bridge_with_the_graph():
    out = subprocess.run([sys.executable, "-m", "pam_arm.cli", "run", "--live", "--mode",
                          "lockstep", "--duration", "0.5", "-s", f"{BRIDGE_NODE}:port=0"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Foxglove WebSocket server on ws://127.0.0.1:" in out.stderr
    assert "done: 0.5 s of sim time in 500 steps" in out.stderr


def test_live_processes_include_the_bridge_before_the_plant():
    args = parser().parse_args(["run", "--live", "--processes"])
    assert args.live
    cmds = graph.commands({BRIDGE_NODE: {"port": 0}}, live=True)
    modules = [c[2] for c in cmds]
    assert modules.index("pam_arm_live.bridge") < modules.index("pam_arm_sim.node")
    assert "port:=0" in cmds[modules.index("pam_arm_live.bridge")]
    assert "pam_arm_live.bridge" not in [c[2] for c in graph.commands({})]


def test_a_port_in_use_is_one_line_not_a_traceback(context, params):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(StartupError, match=f"cannot serve on 127.0.0.1:{port}"):
            BridgeNode(context=context, parameter_overrides=params(port=port))


def test_bad_bridge_parameters_are_refused_at_start(context, params):
    with pytest.raises(StartupError, match="topic_rates"):
        BridgeNode(context=context, parameter_overrides=params(port=0, topic_rates=["nohz"]))
