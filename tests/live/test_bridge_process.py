"""``pam-arm-bridge`` as a process of its own beside a lockstep graph, as a Foxglove client
sees it: every node's parameters (the bridge started before the graph or after it), a set
answered with the values then in force, refusals that name the parameter, the value and the
rule, and the subprotocols a client may offer."""

from __future__ import annotations

import subprocess
import sys

import pytest
from websockets.exceptions import InvalidStatus

LAW = "/pam_arm_controller.law"
EXPONENT = "/pam_arm_controller.sta.exponent"


def _bridge(processes) -> int:
    """Start ``pam-arm-bridge`` on a free port; returns the port from its first line."""
    proc = processes.start([sys.executable, "-m", "pam_arm_live.bridge", "--ros-args",
                            "-p", "port:=0"], stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()
    assert "Foxglove WebSocket server on ws://127.0.0.1:" in line, line
    return int(line.split("ws://127.0.0.1:")[1].split()[0])


@pytest.fixture
def arm(graph_alone, processes, client):
    """``arm(bridge_first)``: (the graph, a client of a bridge process), started in that
    order; both stopped after the test."""

    def make(bridge_first: bool):
        port = _bridge(processes) if bridge_first else None
        g = graph_alone()
        return g, client(port or _bridge(processes))

    return make


def _has_everyones(c) -> bool:
    every = c.parameters([])
    return (every.get(LAW) == "csmc" and every.get("/pam_arm_sim.mode") == "lockstep"
            and every.get("/pam_arm_reference.profile") == "sines"
            and every.get("/pam_arm_bridge.max_rate") == 100.0)


@pytest.mark.parametrize("bridge_first", [True, False], ids=["bridge first", "graph first"])
def test_every_nodes_parameters_are_served(arm, bridge_first):
    # The bridge's own include topic_rates, an empty list: declared by type alone, rclpy
    # answers a get naming it with no values at all.
    g, c = arm(bridge_first)
    assert c.pump(lambda: _has_everyones(c))


def test_a_set_is_answered_with_the_values_in_force(arm):
    g, c = arm(bridge_first=True)
    c.pump(lambda: _has_everyones(c))
    assert c.set_parameters({LAW: "sta"}) == {LAW: "sta"}
    assert g.node("pam_arm_controller").params.config.law == "sta"
    # Refused: the answer holds the old value, and a status says why.
    assert c.set_parameters({EXPONENT: 0.9}) == {EXPONENT: 0.5}
    c.pump(lambda: c.ops("status", level=2))
    reason = c.ops("status", level=2)[0]["message"]
    assert reason.startswith("/pam_arm_controller: sta.exponent = 0.9 refused: ")
    assert "Max: 0.5" in reason, reason
    assert g.node("pam_arm_controller").params.config.sta_exponent == 0.5


def test_an_unknown_parameter_is_named_in_the_refusal(arm):
    g, c = arm(bridge_first=True)
    c.pump(lambda: _has_everyones(c))
    assert c.set_parameters({"/pam_arm_controller.sta.gian": 3.0}) == {}
    c.pump(lambda: c.ops("status", level=2))
    reason = c.ops("status", level=2)[0]["message"]
    assert reason == ("/pam_arm_controller: sta.gian = 3.0 refused: the node has no such "
                      "parameter (only declared ones can be set)"), reason


def test_which_subprotocols_connect(processes, client):
    port = _bridge(processes)
    both = client(port, ("foxglove.websocket.v1", "foxglove.sdk.v1"))
    assert both.ws.subprotocol == "foxglove.sdk.v1"
    both.pump(lambda: both.ops("serverInfo"))
    # foxglove-sdk 0.30 (as foxglove_bridge 3.x) speaks only the new name; the README says
    # which clients offer it.
    with pytest.raises(InvalidStatus, match="400"):
        client(port, ("foxglove.websocket.v1",))
