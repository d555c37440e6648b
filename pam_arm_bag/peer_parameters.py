"""The parameters of the graph's other nodes, for the recorder: read through each node's
parameter services when it appears, then followed through ``/parameter_events``, and stored
in the bag as snapshots (:mod:`pam_arm_bag.parameters`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from pam_arm_bag.writer import BagWriter

__all__ = ["PeerParameters"]

_QUERY_TIMEOUT = 5.0  # [s] give up on a node whose parameter services do not answer


class _Peer:
    """Parameter state of one node of the graph."""

    def __init__(self) -> None:
        self.values: dict[str, Any] | None = None
        self.list_client = None
        self.get_client = None
        self.pending = None  # the future in flight
        self.asked = 0.0  # monotonic time of the last request
        self.done = False


class PeerParameters:
    """Every other node's parameters into ``writer``, with log times from ``now()`` [ns].

    The clients are made on ``node`` (the recorder), whose executor answers them; call
    :meth:`poll` from its discovery timer and :meth:`on_event` with each parameter event
    recorded.
    """

    def __init__(self, node: Node, writer: BagWriter, now: Callable[[], int]) -> None:
        self._node = node
        self._writer = writer
        self._now = now
        self._me = node.get_fully_qualified_name()
        self._peers: dict[str, _Peer] = {}

    def poll(self) -> None:
        """Start following nodes that appeared, forget those that left, and ask the ones
        whose services are ready (again, once a request went unanswered for 5 s).
        """
        present = set()
        for name, namespace in self._node.get_node_names_and_namespaces():
            fqn = (namespace.rstrip("/") + "/" + name) if namespace != "/" else "/" + name
            present.add(fqn)
            if fqn == self._me or fqn in self._peers:
                continue
            self._peers[fqn] = _Peer()
        for fqn in list(self._peers):
            peer = self._peers[fqn]
            if fqn not in present:  # gone (or restarted): a new instance is queried again
                self._drop(fqn)
                continue
            waiting = peer.pending is not None and time.monotonic() - peer.asked < _QUERY_TIMEOUT
            if peer.done or waiting:
                continue
            self._ask(fqn, peer)

    def _ask(self, fqn: str, peer: _Peer) -> None:
        node = self._node
        if peer.list_client is None:
            peer.list_client = node.create_client(ListParameters, f"{fqn}/list_parameters")
            peer.get_client = node.create_client(GetParameters, f"{fqn}/get_parameters")
        if not (peer.list_client.service_is_ready() and peer.get_client.service_is_ready()):
            return
        peer.asked = time.monotonic()
        peer.pending = peer.list_client.call_async(ListParameters.Request())
        peer.pending.add_done_callback(lambda f: self._on_list(fqn, f))

    def _drop(self, fqn: str) -> None:
        peer = self._peers.pop(fqn, None)
        if peer is not None:
            for client in (peer.list_client, peer.get_client):
                if client is not None:
                    self._node.destroy_client(client)

    def _on_list(self, fqn: str, future) -> None:
        peer = self._peers.get(fqn)
        if peer is None or future.result() is None:
            return
        names = list(future.result().result.names)
        request = GetParameters.Request(names=names)
        peer.pending = peer.get_client.call_async(request)
        peer.pending.add_done_callback(lambda f: self._on_get(fqn, names, f))

    def _on_get(self, fqn: str, names: list[str], future) -> None:
        peer = self._peers.get(fqn)
        if peer is None or future.result() is None or self._writer.closed:
            return
        values = {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}
        if peer.values is not None:  # events came first: they are newer
            values.update(peer.values)
        peer.values = values
        peer.done = True
        peer.pending = None
        self._writer.add_parameters(fqn, values, self._now(), "start")
        for client in (peer.list_client, peer.get_client):
            self._node.destroy_client(client)
        peer.list_client = peer.get_client = None

    def on_event(self, event: ParameterEvent, log_time: int) -> None:
        """Apply one event of another node; a new snapshot once its full set is known."""
        peer = self._peers.setdefault(event.node, _Peer())
        values = dict(peer.values or {})
        for p in list(event.new_parameters) + list(event.changed_parameters):
            values[p.name] = parameter_value_to_python(p.value)
        for p in event.deleted_parameters:
            values.pop(p.name, None)
        peer.values = values
        if peer.done:
            self._writer.add_parameters(event.node, values, log_time, "parameter_event")
