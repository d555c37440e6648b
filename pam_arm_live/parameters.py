"""Every node's parameters as the Foxglove protocol's Parameters capability, through the
standard ``rcl_interfaces`` parameter services (what ``ros2 param`` uses).

A Foxglove parameter is named ``<node's fully qualified name>.<parameter>``, e.g.
``/pam_arm_controller.law``, as foxglove_bridge names them, so layouts made against a ROS
install work here too.

The Foxglove server calls its listener from its own threads while rclpy spins in the
node's; the rclpy thread never waits for the server's. So the values come from a cache,
filled from each node's services when it appears and kept current from
``/parameter_events``. A set is sent to the node at once; :meth:`ParameterMirror.set` gives
an event that is set once every node has answered and the cache holds the values then in
force, which the server's thread may wait for (a bounded wait) to answer with the updated
values. A refusal also comes as an error status with the node's reason, and the old value
again.

A node's answers are not taken for granted: between processes a parameter service that has
matched a client's request topic but not yet its response topic drops its answer (rmw logs
"failed to send response"), so a node whose parameters have not come is asked again each
:data:`RETRY_NS`. And rclpy answers a get with no values at all when one of the names has
none (a parameter declared by type alone, as an empty list is): such a node is asked name
by name, and the names with no value are left out.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterEvent, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from pam_arm_common.ros.internals import destroy_parameter_client

__all__ = ["ParameterMirror", "split_name", "RETRY_NS"]

#: A node whose parameters have not come this long after it was asked is asked again [ns].
RETRY_NS = 1_000_000_000


def split_name(name: str) -> tuple[str, str]:
    """``/ns/node.sta.gain`` → (``/ns/node``, ``sta.gain``): node names hold no dot, so the
    first dot after the last slash ends the node's name.
    """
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
        self._asked: dict[str, int] = {}  # node → when its parameters were last asked [ns]
        self._known: set[str] = set()  # nodes whose parameters came from their services
        self._listed: set[str] = set()  # nodes the graph has listed
        self._gone: dict[str, int] = {}  # node → since when the graph has not listed it [ns]
        node.create_subscription(ParameterEvent, "/parameter_events", self._on_event, 100)

    # -- the graph ------------------------------------------------------------------------
    def poll(self) -> None:
        """Ask each new node for its parameters once its services are there, and again each
        :data:`RETRY_NS` until they have come.
        """
        present = {_fqn(ns, n) for n, ns in self._node.get_node_names_and_namespaces()}
        for fqn in present - set(self._clients):
            self._clients[fqn] = AsyncParameterClient(self._node, fqn)
        self._listed |= present
        now = time.monotonic_ns()
        for fqn in list(self._clients):
            if fqn not in present:
                # Gone from the graph for RETRY_NS (a loaded graph's list can miss a node for a
                # moment); one heard of by its parameter events only may not be listed yet
                # (discovery of node names can lag): kept.
                gone = self._gone.setdefault(fqn, now)
                if fqn in self._listed and now - gone >= RETRY_NS:
                    self._forget(fqn)
                continue
            self._gone.pop(fqn, None)
            if fqn not in self._known and self._clients[fqn].services_are_ready():
                if now - self._asked.get(fqn, now - RETRY_NS) >= RETRY_NS:
                    self._asked[fqn] = now
                    self._clients[fqn].list_parameters(
                        callback=lambda f, fqn=fqn: self._on_list(fqn, f))

    def _forget(self, fqn: str) -> None:
        destroy_parameter_client(self._node, self._clients.pop(fqn))
        self._asked.pop(fqn, None)
        self._known.discard(fqn)
        self._listed.discard(fqn)
        self._gone.pop(fqn, None)
        with self._lock:
            self._values.pop(fqn, None)

    def _on_list(self, fqn: str, future) -> None:
        client = self._clients.get(fqn)
        if client is None or future.result() is None:
            return
        names = list(future.result().result.names)
        client.get_parameters(names, callback=lambda f: self._on_get(fqn, names, f))

    def _on_get(self, fqn: str, names: list[str], future, then=None) -> None:
        """The answer to a get of ``names``: all of the node's (then it is known), or, with
        ``then``, those a set changed.
        """
        client, answer = self._clients.get(fqn), future.result()
        if client is None or answer is None:
            return _call(then)
        if len(answer.values) == len(names):
            self._store(fqn, dict(zip(names, answer.values)))
            if then is None:
                self._known.add(fqn)
        elif len(names) > 1 and then is None:  # a name with no value: one by one
            each = _Countdown(len(names), lambda: self._known.add(fqn))
            for n in names:
                client.get_parameters([n], callback=lambda f, n=n: self._on_one(fqn, n, f, each))
        _call(then)

    def _on_one(self, fqn: str, name: str, future, each: _Countdown) -> None:
        answer = future.result()
        if answer is None or fqn not in self._clients:
            return  # never known: the node is asked again
        if answer.values:
            self._store(fqn, {name: answer.values[0]})
        each.one()

    def _store(self, fqn: str, values: dict) -> None:
        cached = {n: _cached(v) for n, v in values.items()}
        with self._lock:
            self._values.setdefault(fqn, {}).update(cached)
        self._publish([(f"{fqn}.{n}", *v) for n, v in cached.items()])

    def _on_event(self, event: ParameterEvent) -> None:
        fqn = event.node
        if fqn not in self._clients:  # settable as soon as its parameters are shown
            self._clients[fqn] = AsyncParameterClient(self._node, fqn)
        changed = {p.name: _cached(p.value)
                   for p in list(event.new_parameters) + list(event.changed_parameters)
                   if p.value.type != ParameterType.PARAMETER_NOT_SET}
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

    def set(self, values: list[tuple[str, Any]]) -> threading.Event:
        """Send each node its new values. The event returned is set once every node has
        answered (or cannot be asked) and the cache holds the values then in force; a refusal
        also comes through ``status`` (see the module docstring).
        """
        by_node: dict[str, list[Parameter]] = {}
        for name, value in values:
            try:
                fqn, param = split_name(name)
                by_node.setdefault(fqn, []).append(Parameter(param, value=value))
            except (ValueError, TypeError) as exc:
                self._status(f"cannot set {name} to {value!r}: {exc}")
        done = _Countdown(len(by_node))
        for fqn, params in by_node.items():
            client = self._clients.get(fqn)
            if client is None:
                self._status(f"cannot set {', '.join(_shown(p) for p in params)}: "
                             f"no node {fqn} in the graph")
                done.one()
                continue
            client.set_parameters(params, callback=lambda f, fqn=fqn, params=params:
                                  self._on_set(fqn, params, f, done.one))
        return done.event

    def _on_set(self, fqn: str, params: list[Parameter], future, then) -> None:
        response = future.result()
        if response is None:
            self._status(f"{fqn}: no answer to a parameter set")
            return then()
        refused, taken = [], []
        for p, result in zip(params, response.results):
            if result.successful:
                taken.append(p.name)
                continue
            undeclared = "undeclared" in result.reason
            if not undeclared:
                refused.append(p.name)
            reason = (result.reason if not undeclared
                      else "the node has no such parameter (only declared ones can be set)")
            self._status(f"{fqn}: {_shown(p)} refused: {reason}")
        with self._lock:
            old = self._values.get(fqn, {})
            back = [(f"{fqn}.{n}", *old[n]) for n in refused if n in old]
            unknown = [n for n in refused if n not in old]
        if back:  # the client showed the value it asked for: show the one in force again
            self._publish(back)
        wanted = taken + unknown  # a refused one not cached yet: asked, so the answer holds it
        if not wanted:
            return then()
        # The values in force, as the node holds them (it may coerce, e.g. 2 to 2.0).
        self._clients[fqn].get_parameters(
            wanted, callback=lambda f: self._on_get(fqn, wanted, f, then))


class _Countdown:
    """An event set (and ``then`` called) once :meth:`one` has been called ``n`` times (at
    once when ``n`` is 0).
    """

    def __init__(self, n: int, then: Callable[[], None] | None = None) -> None:
        self.event, self._lock = threading.Event(), threading.Lock()
        self._left, self._then = n, then
        if n == 0:
            self._done()

    def one(self) -> None:
        with self._lock:
            self._left -= 1
            done = self._left == 0
        if done:
            self._done()

    def _done(self) -> None:
        self.event.set()
        _call(self._then)


def _call(then) -> None:
    if then is not None:
        then()


def _cached(value) -> tuple[Any, bool]:
    """A ``ParameterValue`` as the cache holds it: (Python value, whether it is a double)."""
    return (parameter_value_to_python(value), value.type in (
        ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_DOUBLE_ARRAY))


def _shown(p: Parameter) -> str:
    return f"{p.name} = {p.value!r}"
