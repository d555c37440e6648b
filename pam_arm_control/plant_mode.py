"""What the controller knows of the plant (the node that sends the states): which time mode it
runs in, learnt from the plant itself, so that the user sets it in one place (the sender is
asked for its ``mode`` parameter over its standard parameter service, and its answer is
followed); and whether a ΔP published now reaches it.

A sender with no ``mode`` (a rig's own driver, a foreign node) is taken as realtime, but only
while no plant has said otherwise: anyone may publish states.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient

from pam_arm_common.names import MODES, REALTIME, UNKNOWN_NODE
from pam_arm_common.ros.clocks import wall_timer
from pam_arm_common.ros.graph import matched, node_key
from pam_arm_common.ros.internals import destroy_parameter_client

__all__ = ["PlantMode"]

_PLANT_WAIT = 1.0  # [s] wall time the first lockstep answer waits for the plant's subscription


class PlantMode:
    """The mode of the plant whose states ``node`` takes on ``topic``: ``mode`` is None until
    an answer has come; ``on_change(mode, sender, why)`` is called when it changes.
    """

    def __init__(self, node: Node, topic: str, on_change: Callable[[str, str, str], None]):
        self.mode: str | None = None
        self.reached = False  #: a ΔP published now reaches the plant (see :meth:`reach`)
        self._node, self._topic, self._on_change = node, topic, on_change
        # Each publisher of the states (by its gid: a restarted plant is a new one) → its
        # node's name and a parameter client, until the client has asked.
        self._asked: dict[bytes, tuple[str, AsyncParameterClient | None]] = {}
        self._spent: list[AsyncParameterClient] = []  # answered: to destroy
        self._until_known = wall_timer(node, 0.02, self._ask_until_known)

    def forget(self) -> None:
        """A new run: its plant may run in another mode, so ask again."""
        for _, client in self._asked.values():
            if client is not None:
                destroy_parameter_client(self._node, client)
        self._asked.clear()
        self.mode = None
        self.reached = False
        self._until_known.reset()

    def reach(self, command_pub, state_pub, wait_for: tuple, since: float) -> bool:
        """Whether a ΔP published now on ``command_pub`` reaches the plant: what the first
        lockstep answer waits for (it is then :attr:`reached` for the rest of the run).

        When the sender of the states does not subscribe ``delta_p`` (a bag replayed into the
        controller), once a state has waited a second (since ``since``, monotonic) every
        matched subscriber, or none, will do. The nodes of ``wait_for`` must be matched on
        ``command_pub`` and ``state_pub`` first.
        """
        node = self._node
        if wait_for and not self._reaches(wait_for, (command_pub, state_pub)):
            return False
        senders = node.get_publishers_info_by_topic(self._topic)
        plant = (senders[0].node_namespace, senders[0].node_name) if senders else None
        if plant is not None and matched(node, command_pub, plant):
            self.reached = True
        elif time.monotonic() - since > _PLANT_WAIT:
            subscribers = node.get_subscriptions_info_by_topic(command_pub.topic_name)
            self.reached = command_pub.get_subscription_count() >= len(subscribers)
        return self.reached

    def _reaches(self, wait_for: tuple, publishers: tuple) -> bool:
        """Each node of ``wait_for`` is matched on one of ``publishers`` at least (a recorder
        of a few topics may take only one of them), and each publisher reaches every
        subscriber its topic shows, if it shows any.
        """
        node = self._node
        for name in wait_for:
            key = node_key(node, name)
            if not any(matched(node, pub, needs=key) for pub in publishers):
                return False
        return all(matched(node, pub) or not node.get_subscriptions_info_by_topic(pub.topic_name)
                   for pub in publishers)

    def ask(self) -> None:
        """Ask every sender of the states not asked yet (a killed one lingers in discovery for
        a while and never answers: the others are asked all the same).
        """
        node = self._node
        while self._spent:
            destroy_parameter_client(node, self._spent.pop())
        for sender in node.get_publishers_info_by_topic(self._topic):
            gid = bytes(sender.endpoint_gid)
            if sender.node_name == UNKNOWN_NODE:
                # Discovery can show an endpoint before its node's name: asked now, a client of
                # that name would never be answered, and a realtime plant would be answered
                # as in lockstep (each state waiting for its own reference) for the whole run.
                continue
            if gid not in self._asked:
                name = f"{sender.node_namespace.rstrip('/')}/{sender.node_name}"
                self._asked[gid] = name, AsyncParameterClient(node, name)
        for gid, (name, client) in self._asked.items():
            if client is not None and client.services_are_ready():
                self._asked[gid] = name, None
                client.get_parameters(["mode"]).add_done_callback(
                    lambda future, name=name, client=client: self._answered(name, future, client))

    def _ask_until_known(self) -> None:
        if self.mode is None:
            self.ask()
        else:
            self._until_known.cancel()

    def _answered(self, name: str, future, client) -> None:
        self._spent.append(client)  # destroyed on the next ask: not inside its own callback
        if future.result() is None:
            return  # no answer: the sender went away; the next one is asked
        values = future.result().values
        if values and values[0].type == ParameterType.PARAMETER_STRING:
            mode, why = values[0].string_value, ""
        elif self.mode is None:
            mode, why = REALTIME, " (it has no mode parameter)"
        else:
            return  # one with no mode overrides no plant's
        if mode in MODES and mode != self.mode:
            self.mode = mode
            self._on_change(mode, name, why)
