"""The plant's gate on ``delta_p``: whose ΔP drive the arm. No ROS here.

Only the controller's ΔP may count: in lockstep each is a step, in realtime the newest is held
over the next steps, so a stranger's would drive the arm. The plant takes every ΔP
with the gid of its publisher (:mod:`pam_arm_common.ros.sender`) and hands it to a
:class:`SenderGate`, which answers for each one:

* **accept**: its publisher is a controller, a node that takes the plant's states;
* **hold**: the graph does not show its publisher yet (discovery can lag a message by a few
  ms, and the controller's first answer after a restart must not be lost): it waits, for up
  to ``hold`` seconds of wall time, and is decided again when the graph is next asked;
* **refuse**: its publisher is shown and takes no states, so it is not the controller; or the
  graph has not shown it for ``hold`` seconds.

Whether a publisher is not the controller is asked of the graph when its ΔP is there, never
taken from an older answer (one given between the controller's publisher and its subscription
coming on the graph would refuse its answers for ever), at most every ``refresh`` seconds
while the same publishers wait. Controllers found are kept: a node seen taking no states may
be a controller whose subscription is not on the graph yet.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from pam_arm_common.names import UNKNOWN_NODE

__all__ = ["SenderGate", "Verdict", "Decision", "graph_senders", "NEVER_SHOWN"]

#: s of wall time a ΔP waits for the graph to show its sender: discovery can lag a message by
#: a few ms, and the controller's first answer after a restart must not be lost.
HOLD = 5.0
#: s; while the same ΔP wait for their senders, the graph is asked again at most this often.
REFRESH = 0.05

#: Who a refusal names when the graph never showed the publisher.
NEVER_SHOWN = "a publisher the graph never showed"

#: gid → (node, whether the node takes the states), as :func:`graph_senders` gives them.
Senders = Mapping[bytes, tuple[str, bool]]


class Verdict(enum.Enum):
    """What becomes of one ΔP."""

    ACCEPT = "accept"  #: the controller's: a step
    HOLD = "hold"  #: its publisher not shown yet: waits
    REFUSE = "refuse"  #: not the controller's, or never shown: counted, no step


@dataclass(frozen=True)
class Decision:
    """The verdict on one ΔP (``data``: its serialized ``std_msgs/Float64``)."""

    verdict: Verdict
    data: bytes
    sender: str = ""  #: the publisher's node (refused: who is named)
    reason: str = ""  #: why it was refused
    refused_so_far: int = 0  #: ΔP refused from ``sender``, this one included
    never_shown: bool = False  #: refused because the graph never showed the publisher


@dataclass(frozen=True)
class _Waiting:
    since: float  # monotonic wall time it was taken [s]
    data: bytes
    gid: bytes


@dataclass
class SenderGate:
    """The ΔP of a plant, decided by their senders (see the module docstring).

    ``states`` is the resolved name of the states' topic (said in refusals), ``hold`` and
    ``refresh`` are in seconds of wall time.
    """

    states: str = "/joint_states"
    hold: float = HOLD
    refresh: float = REFRESH
    controllers: dict[bytes, str] = field(default_factory=dict)  #: gid → node, found so far
    refused: dict[str, int] = field(default_factory=dict)  #: sender → its ΔP refused
    #: The plant's subscription served by its executor only wakes it up (the ΔP are taken
    #: from the sender subscription): wake-ups, ΔP taken, and wake-ups that came before their
    #: ΔP had reached the sender subscription (the plant's periodic check takes it then).
    wakeups: int = 0
    taken: int = 0
    early_wakeups: int = 0
    _waiting: list[_Waiting] = field(default_factory=list)
    _refreshed: float = 0.0  # when the graph was last asked [s]

    def decide(self, now: float, arrivals: Iterable[tuple[bytes, bytes]],
               senders: Callable[[], Senders], wakeup: bool = False) -> list[Decision]:
        """Decide every ΔP waiting and every one of ``arrivals`` ((data, gid), newly taken), in
        the order they came. ``senders()`` asks the graph (:func:`graph_senders`), only when
        a publisher is not known as a controller; ``wakeup`` counts a call made because the
        executor's subscription woke the plant.
        """
        self.wakeups += wakeup
        held, self._waiting = self._waiting, []
        waited = {w.gid for w in held}
        for data, gid in arrivals:
            held.append(_Waiting(now, data, gid))
            self.taken += 1
        decisions = self._decide(now, held, waited, senders) if held else []
        if wakeup and self.taken < self.wakeups:
            self.early_wakeups += 1
        return decisions

    def _decide(self, now: float, held: list[_Waiting], waited: set[bytes],
                senders: Callable[[], Senders]) -> list[Decision]:
        undecided = {w.gid for w in held} - self.controllers.keys()
        shown: Senders = {}
        if undecided and (undecided - waited or now - self._refreshed >= self.refresh):
            shown = senders()
            self._refreshed = now
            self.controllers.update({g: node for g, (node, takes) in shown.items() if takes})
        decisions = []
        for w in held:
            if w.gid in self.controllers:
                decisions.append(Decision(Verdict.ACCEPT, w.data, self.controllers[w.gid]))
            elif w.gid in shown:
                decisions.append(self._refuse(w.data, shown[w.gid][0],
                                              f"it takes no {self.states}: not the controller"))
            elif now - w.since < self.hold:
                self._waiting.append(w)
                decisions.append(Decision(Verdict.HOLD, w.data))
            else:
                decisions.append(self._refuse(w.data, NEVER_SHOWN,
                                              f"not on the graph for {self.hold:g} s", True))
        return decisions

    def _refuse(self, data: bytes, sender: str, reason: str,
                never_shown: bool = False) -> Decision:
        n = self.refused[sender] = self.refused.get(sender, 0) + 1
        return Decision(Verdict.REFUSE, data, sender, reason, n, never_shown)


def _node(info) -> str:
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def graph_senders(readers: Sequence, matched_readers: int, publishers: Sequence) -> Senders:
    """The ``delta_p`` publishers the graph shows, as the gate needs them: gid → (node,
    whether the node takes the states, i.e. is a controller).

    ``readers`` and ``publishers`` are the graph's endpoint infos (``node_name``,
    ``node_namespace``, ``endpoint_gid``) of the states' subscribers and of the ``delta_p``
    publishers, ``matched_readers`` the subscribers the states' publisher has matched. Left
    out, so that their ΔP wait: one whose node the graph does not know yet, and one not among
    the states' readers while the graph does not show every reader by its node (a
    controller's subscription may show after its publisher; a ΔP of its refused would be
    lost, and the run would wait for ever).
    """
    known = {_node(i) for i in readers if i.node_name != UNKNOWN_NODE}
    every_reader = (all(i.node_name != UNKNOWN_NODE for i in readers)
                    and len(readers) >= matched_readers)
    senders = {}
    for i in publishers:
        controller = _node(i) in known
        if i.node_name != UNKNOWN_NODE and (controller or every_reader):
            senders[bytes(i.endpoint_gid)] = (_node(i), controller)
    return senders
