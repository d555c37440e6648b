"""The lockstep plant's sender gate alone, with made-up graphs and times: the controller's ΔP
are accepted, another node's refused and counted, one whose sender the graph does not show
yet held, then refused after ``hold`` seconds; the graph is asked only when it must be."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from pam_arm_common.names import UNKNOWN_NODE
from pam_arm_sim.sender_gate import NEVER_SHOWN, SenderGate, Verdict, graph_senders

CONTROLLER, OTHER, LATE = b"c" * 16, b"o" * 16, b"l" * 16


class Graph:
    """What the graph shows: gid → (node, takes the states), and how often it was asked."""

    def __init__(self, shown=None):
        self.shown = dict(shown or {})
        self.asked = 0

    def __call__(self):
        self.asked += 1
        return dict(self.shown)


def verdicts(decisions):
    return [(d.verdict, d.data) for d in decisions]


def test_the_controller_s_delta_p_are_accepted_and_the_graph_asked_once():
    gate, graph = SenderGate(), Graph({CONTROLLER: ("/pam_arm_controller", True)})
    assert verdicts(gate.decide(0.0, [(b"1", CONTROLLER)], graph)) == [(Verdict.ACCEPT, b"1")]
    assert verdicts(gate.decide(0.001, [(b"2", CONTROLLER)], graph)) == [(Verdict.ACCEPT, b"2")]
    assert graph.asked == 1  # a controller found is kept
    assert gate.controllers == {CONTROLLER: "/pam_arm_controller"}
    assert gate.taken == 2 and gate.refused == {}


def test_a_node_that_takes_no_states_is_refused_named_and_counted_each_time():
    gate = SenderGate(states="/arm2/joint_states")
    graph = Graph({CONTROLLER: ("/pam_arm_controller", True), OTHER: ("/other_node", False)})
    decisions = gate.decide(0.0, [(b"a", OTHER), (b"1", CONTROLLER), (b"b", OTHER)], graph)
    assert verdicts(decisions) == [(Verdict.REFUSE, b"a"), (Verdict.ACCEPT, b"1"),
                                   (Verdict.REFUSE, b"b")]
    first, _, second = decisions
    assert (first.sender, first.refused_so_far, second.refused_so_far) == ("/other_node", 1, 2)
    assert first.reason == "it takes no /arm2/joint_states: not the controller"
    assert not first.never_shown
    assert gate.refused == {"/other_node": 2}


def test_a_sender_not_shown_yet_is_held_then_accepted_once_the_graph_shows_a_controller():
    gate, graph = SenderGate(), Graph()
    assert verdicts(gate.decide(0.0, [(b"1", LATE)], graph)) == [(Verdict.HOLD, b"1")]
    # The same sender still waits: the graph is asked again only after ``refresh``.
    assert gate.decide(0.01, [], graph)[0].verdict is Verdict.HOLD
    assert graph.asked == 1
    graph.shown[LATE] = ("/pam_arm_controller", True)
    assert verdicts(gate.decide(0.06, [(b"2", LATE)], graph)) == [(Verdict.ACCEPT, b"1"),
                                                                   (Verdict.ACCEPT, b"2")]
    assert graph.asked == 2


def test_a_new_sender_asks_the_graph_at_once():
    gate, graph = SenderGate(), Graph()
    gate.decide(0.0, [(b"1", LATE)], graph)
    graph.shown[OTHER] = ("/other_node", False)
    decisions = gate.decide(0.001, [(b"a", OTHER)], graph)  # well within ``refresh``
    assert graph.asked == 2
    assert verdicts(decisions) == [(Verdict.HOLD, b"1"), (Verdict.REFUSE, b"a")]


def test_a_sender_the_graph_never_shows_is_refused_after_the_hold():
    gate, graph = SenderGate(hold=5.0), Graph()
    gate.decide(0.0, [(b"1", LATE)], graph)
    assert gate.decide(4.9, [], graph)[0].verdict is Verdict.HOLD
    (refused,) = gate.decide(5.0, [], graph)
    assert (refused.verdict, refused.data, refused.sender) == (Verdict.REFUSE, b"1", NEVER_SHOWN)
    assert refused.never_shown and refused.reason == "not on the graph for 5 s"
    assert gate.decide(5.1, [], graph) == []  # nothing waits any more


def test_wake_ups_that_came_before_their_delta_p_are_counted():
    gate, graph = SenderGate(), Graph({CONTROLLER: ("/c", True)})
    gate.decide(0.0, [], graph, wakeup=True)  # woken, but the ΔP is not there yet
    gate.decide(0.0, [(b"1", CONTROLLER)], graph)  # the watch timer takes it
    gate.decide(0.001, [(b"2", CONTROLLER)], graph, wakeup=True)
    assert (gate.wakeups, gate.taken, gate.early_wakeups) == (2, 2, 1)


def endpoint(node, gid=b"", namespace="/"):
    return SimpleNamespace(node_name=node, node_namespace=namespace, endpoint_gid=list(gid))


@pytest.mark.parametrize("readers, matched, shown", [
    # the controller reads the states: a controller; the other publisher does not: refused
    ([endpoint("pam_arm_controller")], 1,
     {CONTROLLER: ("/pam_arm_controller", True), OTHER: ("/other_node", False)}),
    # a reader the graph shows without its node: only readers named are sure, others wait
    ([endpoint("pam_arm_controller"), endpoint(UNKNOWN_NODE)], 2,
     {CONTROLLER: ("/pam_arm_controller", True)}),
    # more readers matched than shown: the same
    ([endpoint("pam_arm_controller")], 2, {CONTROLLER: ("/pam_arm_controller", True)}),
])
def test_graph_senders_tell_a_controller_only_when_the_graph_is_sure(readers, matched, shown):
    publishers = [endpoint("pam_arm_controller", CONTROLLER), endpoint("other_node", OTHER),
                  endpoint(UNKNOWN_NODE, LATE)]
    assert graph_senders(readers, matched, publishers) == shown


def test_graph_senders_name_nodes_with_their_namespace():
    readers = [endpoint("pam_arm_controller", namespace="/arm2")]
    publishers = [endpoint("pam_arm_controller", CONTROLLER, "/arm2")]
    assert graph_senders(readers, 1, publishers) == {CONTROLLER: ("/arm2/pam_arm_controller",
                                                                  True)}
