"""Every node's parameters as the Foxglove protocol's Parameters capability, through the
standard ``rcl_interfaces`` parameter services (what ``ros2 param`` uses).

A Foxglove parameter is named ``<node's fully qualified name>.<parameter>``, e.g.
``/pam_arm_controller.law``, as foxglove_bridge names them, so layouts made against a ROS
install work here too.

The Foxglove server calls its listener from its own threads while rclpy spins in the
node's; neither may wait for the other. So the values come from a cache, filled from each
node's services when it appears and kept current from ``/parameter_events``; a set is sent
to the node at once and answered with the values in force, and its outcome follows as a
parameter update (accepted) or as an error status with the node's reason and the old value
again (refused).
"""

from __future__ import annotations

import threading
from typing import Any, Callable

from rcl_interfaces.msg import ParameterEvent, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from pam_arm_common.ros.internals import destroy_parameter_client

__all__ = ["ParameterMirror", "split_name"]


def split_name(name: str) -> tuple[str, str]:
    """``/ns/node.sta.gain`` → (``/ns/node``, ``sta.gain``): node names hold no dot, so the
    first dot after the last slash ends the node's name."""
    slash = name.rfind("/")
    dot = name.find(".", slash + 1)
    if slash < 0 or dot < 0:
        raise ValueError(f"{name!r} is not /NODE.PARAMETER")
    return name[:dot], name[dot + 1:]


def _fqn(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


class ParameterMirror:
    """The parameters of every node of the graph, for a Foxglove server.

    ``publish(list_of_(name, value, is_double))`` sends updated values to the subscribed
    clients; ``status(text)`` an error status. Both are called from the rclpy thread.
    """

    def __init__(self, node: Node, publish: Callable[[list], None],
                 status: Callable[[str], None]) -> None:
        self._node = node
        self._publish = publish
        self._status = status
        self._lock = threading.Lock()
        self._values: dict[str, dict[str, tuple[Any, bool]]] = {}
        self._clients: dict[str, AsyncParameterClient] = {}
        self._asked: set[str] = set()
        node.create_subscription(ParameterEvent, "/parameter_events", self._on_event, 100)

    # -- the graph ------------------------------------------------------------------------
    def poll(self) -> None:
        """Ask each new node for its parameters once its services are there."""
        present = {_fqn(ns, n) for n, ns in self._node.get_node_names_and_namespaces()}
        for fqn in present - set(self._clients):
            self._clients[fqn] = AsyncParameterClient(self._node, fqn)
        for fqn in list(self._clients):
            if fqn not in present:
                self._forget(fqn)
            elif fqn not in self._asked and self._clients[fqn].services_are_ready():
                self._asked.add(fqn)
                self._clients[fqn].list_parameters(
                    callback=lambda f, fqn=fqn: self._on_list(fqn, f))

    def _forget(self, fqn: str) -> None:
        destroy_parameter_client(self._node, self._clients.pop(fqn))
        self._asked.discard(fqn)
        with self._lock:
            self._values.pop(fqn, None)

    def _on_list(self, fqn: str, future) -> None:
        client = self._clients.get(fqn)
        if client is None or future.result() is None:
            return
        names = list(future.result().result.names)
        client.get_parameters(names, callback=lambda f: self._on_get(fqn, names, f))

    def _on_get(self, fqn: str, names: list[str], future) -> None:
        if future.result() is None:
            return
        values = {n: (parameter_value_to_python(v), v.type == ParameterType.PARAMETER_DOUBLE
                      or v.type == ParameterType.PARAMETER_DOUBLE_ARRAY)
                  for n, v in zip(names, future.result().values)}
        with self._lock:
            self._values.setdefault(fqn, {}).update(values)
        self._publish([(f"{fqn}.{n}", *v) for n, v in values.items()])

    def _on_event(self, event: ParameterEvent) -> None:
        fqn = event.node
        if fqn not in self._clients:  # settable as soon as its parameters are shown
            self._clients[fqn] = AsyncParameterClient(self._node, fqn)
        changed = {}
        for p in list(event.new_parameters) + list(event.changed_parameters):
            kind = p.value.type
            changed[p.name] = (parameter_value_to_python(p.value),
                               kind in (ParameterType.PARAMETER_DOUBLE,
                                        ParameterType.PARAMETER_DOUBLE_ARRAY))
        with self._lock:
            mine = self._values.setdefault(fqn, {})
            mine.update(changed)
            for p in event.deleted_parameters:
                mine.pop(p.name, None)
        if changed:
            self._publish([(f"{fqn}.{n}", *v) for n, v in changed.items()])

    # -- the server's side (any thread) ---------------------------------------------------
    def get(self, names: list[str]) -> list[tuple[str, Any, bool]]:
        """(name, value, is_double) of ``names`` (all when empty) that are known."""
        with self._lock:
            every = [(f"{fqn}.{n}", *v) for fqn, values in self._values.items()
                     for n, v in values.items()]
        if not names:
            return every
        wanted = set(names)
        return [p for p in every if p[0] in wanted]

    def set(self, values: list[tuple[str, Any]]) -> None:
        """Send each node its new values; the outcome comes back through ``publish`` and
        ``status`` (see the module docstring)."""
        by_node: dict[str, list[Parameter]] = {}
        for name, value in values:
            try:
                fqn, param = split_name(name)
                by_node.setdefault(fqn, []).append(Parameter(param, value=value))
            except (ValueError, TypeError) as exc:
                self._status(f"cannot set {name}: {exc}")
        for fqn, params in by_node.items():
            client = self._clients.get(fqn)
            if client is None:
                self._status(f"cannot set {', '.join(p.name for p in params)}: "
                             f"no node {fqn} in the graph")
                continue
            client.set_parameters(params, callback=lambda f, fqn=fqn, params=params:
                                  self._on_set(fqn, params, f))

    def _on_set(self, fqn: str, params: list[Parameter], future) -> None:
        response = future.result()
        if response is None:
            self._status(f"{fqn}: no answer to a parameter set")
            return
        refused = []
        for p, result in zip(params, response.results):
            if not result.successful:
                self._status(f"{fqn}: {p.name} refused: {result.reason}")
                refused.append(p.name)
        with self._lock:
            old = self._values.get(fqn, {})
            back = [(f"{fqn}.{n}", *old[n]) for n in refused if n in old]
        if back:  # the client showed the value it asked for: show the one in force again
            self._publish(back)
