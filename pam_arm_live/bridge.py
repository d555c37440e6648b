"""The bridge node ``pam_arm_bridge`` (console script ``pam-arm-bridge``): the graph, live in
Foxglove, over a Foxglove WebSocket server (foxglove-sdk; subprotocol ``foxglove.sdk.v1``).

- Every topic of the graph is advertised as it appears (discovery re-checked every 0.5 s;
  hidden topics left out), with the ``ros2msg`` schema rosbag2 would write (the full
  definition, :mod:`pam_arm_common.msgdefs`) and ``cdr`` encoding. Messages go out as they
  came from raw subscriptions, never decoded.
- Each topic is decimated on wall time (``max_rate``, default 100 Hz, and ``topic_rates``
  per topic) before any other work: the loop's 1 kHz is too much for a browser, and the
  bridge must not slow the loop. Its subscriptions are best effort (unless every publisher
  is transient local), so a slow bridge never holds a reliable writer back.
- Every node's parameters, through their parameter services (Parameters capability,
  :mod:`pam_arm_live.parameters`).
- Sim time: with ``use_sim_time`` (default true, as every pam-arm node but the plant) the
  server has the Time capability, sends the time of each ``/clock`` it forwards, and stamps
  every message with the sim time of its receipt.
- ``arm_markers`` (``visualization_msgs/MarkerArray``, ``markers_rate`` Hz of wall time,
  frame ``base``): the arm at q, its muscles by their pressure, a ghost link at q_d
  (:mod:`pam_arm_live.markers`). They are published on the graph too, so RViz sees them.
- ``/diagnostics`` (``pam_arm_bridge: server``, 1 Hz): clients connected and subscribed,
  subscriptions, topics advertised, messages forwarded, decimated, and passed on with no
  subscriber. What the server drops for a slow client is not counted: foxglove-sdk 0.30
  drops the oldest of a client's backlog (``message_backlog_size``, 1024) and only logs it.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import foxglove
from foxglove.websocket import Capability, ServerListener, StatusLevel
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from visualization_msgs.msg import MarkerArray

from pam_arm_common.diagnostics import ERROR, WARN, Report
from pam_arm_common.msgdefs import message_definition
from pam_arm_common.names import (
    ARM_MARKERS,
    BRIDGE_NODE,
    CLOCK,
    DELTA_P,
    JOINT_STATES,
    REFERENCE,
    TOPIC_TYPES,
)
from pam_arm_common.ros.clocks import SimClock, wall_timer
from pam_arm_common.ros.diagnostics import Diagnostics
from pam_arm_common.ros.messages import message_class
from pam_arm_common.ros.parameters import ConfigParameters, use_sim_time_by_default
from pam_arm_common.ros.process import StartupError, run
from pam_arm_common.ros.qos import adapt_request_to_offers, qos_from_profile
from pam_arm_common.usage import answer_help
from pam_arm_live.config import BridgeConfig, rate_for
from pam_arm_live.marker_msgs import arm_markers
from pam_arm_live.parameters import ParameterMirror
from pam_arm_live.sockets import established_connections

__all__ = ["BridgeNode", "main"]

_POLL_PERIOD = 0.5  # [s] discovery of topics and nodes
_DEPTH = 10
#: How long a setParameters waits for the nodes' answers before it is answered with the
#: values the cache then holds [s] (the server's thread waits; rclpy's never does).
SET_WAIT = 2.0


class _Forward:
    """A raw subscription's callback: keep the latest bytes, and pass one message per
    period on to Foxglove. The time check comes first and is all a dropped message costs.
    Counted: ``decimated`` (left out by the rate limit), ``sent`` (handed to the server for
    its subscribed clients), ``unheard`` (through the rate limit, but no client subscribed).
    """

    __slots__ = ("channel", "period_ns", "next_ns", "latest", "stamp", "on_clock", "sent",
                 "decimated", "unheard")

    def __init__(self, channel, period_ns: int, stamp, on_clock=None) -> None:
        self.channel = channel
        self.period_ns = period_ns
        self.next_ns = 0
        self.latest = None
        self.stamp = stamp
        self.on_clock = on_clock
        self.sent = self.decimated = self.unheard = 0

    def __call__(self, msg: bytes) -> None:
        self.latest = msg
        now = time.monotonic_ns()
        if now < self.next_ns:
            self.decimated += 1
            return
        self.next_ns = now + self.period_ns
        if self.on_clock is not None:
            self.on_clock(msg)
        if self.channel.has_sinks():
            self.channel.log(msg, log_time=self.stamp())
            self.sent += 1
        else:
            self.unheard += 1


class _Listener(ServerListener):
    """The server's callbacks (its threads): parameters from the mirror's cache, and who
    subscribes to what, for the diagnostics.
    """

    def __init__(self, bridge: BridgeNode) -> None:
        self.bridge = bridge
        self.subscriptions: set[tuple[int, int]] = set()  # (client id, channel id)
        self.lock = threading.Lock()

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subscriptions.add((client.id, channel.id))

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            self.subscriptions.discard((client.id, channel.id))

    def on_get_parameters(self, client, param_names, request_id=None):
        return [_to_foxglove(*p) for p in self.bridge.mirror.get(list(param_names))]

    def on_set_parameters(self, client, parameters, request_id=None):
        # Answered with the values in force once the nodes have answered: the new ones, or
        # the old ones of a refused set (the spec's "updated values").
        mirror = self.bridge.mirror
        mirror.set([(p.name, _from_foxglove(p.get_value())) for p in parameters]).wait(SET_WAIT)
        return [_to_foxglove(*p) for p in mirror.get([p.name for p in parameters])]


def _from_foxglove(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _to_foxglove(name: str, value: Any, is_double: bool) -> foxglove.Parameter:
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        value = list(value)
        kind = foxglove.ParameterType.Float64Array if is_double and value else None
        return foxglove.Parameter(name, value=value, type=kind)
    if isinstance(value, bytes):
        return foxglove.Parameter(name, value=value, type=foxglove.ParameterType.ByteArray)
    kind = foxglove.ParameterType.Float64 if is_double else None
    return foxglove.Parameter(name, value=value, type=kind)


class BridgeNode(Node):
    """The bridge (see the module docstring). ``kwargs`` go to :class:`rclpy.node.Node`;
    :attr:`port` is the port the server listens on; call :meth:`close` to stop it.

    Parameters
    ----------
    node_name : str
        The node's name.
    """

    def __init__(self, node_name: str = BRIDGE_NODE, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        use_sim_time_by_default(self)
        self.params = ConfigParameters(self, BridgeConfig, self._on_parameters)
        cfg = self.params.config
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        # In sim time the node's clock is set from the /clock the bridge forwards anyway.
        self._sim_clock = SimClock(self) if self.sim_time else None
        self._sim_ns = 0  # the newest /clock [ns]: the sim time of a message's receipt
        self.forwards: dict[str, _Forward] = {}
        self._fox = foxglove.Context()
        self._listener = _Listener(self)
        capabilities = [Capability.Parameters] + ([Capability.Time] if self.sim_time else [])
        try:
            self.server = foxglove.start_server(
                name=f"pam-arm {self.get_fully_qualified_name()}", host=cfg.host,
                port=cfg.port, capabilities=capabilities, server_listener=self._listener,
                supported_encodings=["cdr"], context=self._fox)
        except Exception as exc:  # e.g. the port is taken: one line, exit code 2
            Node.destroy_node(self)
            raise StartupError(f"{node_name}: cannot serve on {cfg.host}:{cfg.port}: "
                               f"{str(exc).strip() or type(exc).__name__}") from None
        self.port = self.server.port
        self.mirror = ParameterMirror(self, self._publish_parameters, self._error)
        self._markers = self.create_publisher(MarkerArray, ARM_MARKERS, 10)
        self._names = {t: self.resolve_topic_name(t) for t in (JOINT_STATES, REFERENCE, DELTA_P)}
        self._timers = [wall_timer(self, _POLL_PERIOD, self._poll),
                        wall_timer(self, 1.0 / cfg.markers_rate, self._draw)]
        self._closed = False
        # The server is a Rust object that refuses a call while another thread's is in it
        # ("Already mutably borrowed": stop() against a forwarded /clock): one call at a time.
        self._server_lock = threading.Lock()
        if self.sim_time:  # the clock first: a message taken before any /clock would be at 0
            self._advertise(CLOCK, TOPIC_TYPES[CLOCK])
        self._poll()
        Diagnostics(self, "server", self.report)
        self.get_logger().info(f"Foxglove WebSocket server on ws://{cfg.host}:{self.port} "
                               f"({'sim' if self.sim_time else 'wall'} time)")

    # -- topics -----------------------------------------------------------------------------
    def _stamp(self) -> int:
        return self._sim_ns if self.sim_time else time.time_ns()

    def _poll(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic not in self.forwards and types and not topic_or_service_is_hidden(topic):
                self._advertise(topic, types[0])
        self.mirror.poll()

    def _advertise(self, topic: str, type_name: str) -> None:
        encoding, text = message_definition(type_name)
        try:
            cls = message_class(type_name)
        except LookupError as exc:
            encoding, text = "unknown", str(exc)
        if encoding == "unknown":
            self.forwards[topic] = None  # asked once
            self.get_logger().warning(
                f"not forwarding {topic} ({type_name}): {text or 'no definition'}")
            return
        schema = foxglove.Schema(name=type_name, encoding=encoding, data=text.encode())
        channel = foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                   context=self._fox)
        rate = rate_for(self.params.config, topic)
        clock = topic == CLOCK and self.sim_time
        forward = _Forward(channel, int(1e9 / rate) if rate > 0 else 0, self._stamp,
                           self._broadcast_time if clock else None)
        offers = [qos_from_profile(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]
        qos = adapt_request_to_offers(offers, _DEPTH)
        if qos.durability == DurabilityPolicy.VOLATILE:
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        self.create_subscription(cls, topic, self._clock_then(forward) if clock else forward,
                                 qos, raw=True)
        self.forwards[topic] = forward

    def _clock_then(self, forward: _Forward):
        """The /clock callback: every tick sets the clock, then goes on as any message."""
        def on_clock(msg: bytes) -> None:
            self._sim_ns = self._sim_clock.on_clock(msg)
            forward(msg)
        return on_clock

    def _broadcast_time(self, msg: bytes) -> None:
        self._serve("broadcast_time", self._sim_ns)

    def _serve(self, method: str, *args) -> None:
        """Call the server's ``method`` unless it is stopped, one call at a time."""
        with self._server_lock:
            if not self._closed:
                getattr(self.server, method)(*args)

    def _on_parameters(self, config: BridgeConfig, names: set) -> None:
        for topic, forward in self.forwards.items():
            if forward is not None:
                rate = rate_for(config, topic)
                forward.period_ns = int(1e9 / rate) if rate > 0 else 0

    # -- parameters -------------------------------------------------------------------------
    def _publish_parameters(self, values: list) -> None:
        self._serve("publish_parameter_values", [_to_foxglove(*v) for v in values])

    def _error(self, text: str) -> None:
        self.get_logger().warning(text)
        self._serve("publish_status", text, StatusLevel.Error)

    # -- the arm in 3D ----------------------------------------------------------------------
    def _latest(self, name: str) -> bytes | None:
        forward = self.forwards.get(self._names[name])
        return None if forward is None else forward.latest

    def _draw(self) -> None:
        markers = arm_markers(*(self._latest(t) for t in (JOINT_STATES, REFERENCE, DELTA_P)))
        if markers is not None:
            self._markers.publish(markers)

    # -- diagnostics ------------------------------------------------------------------------
    def report(self) -> Report:
        """Clients, subscriptions and what was forwarded so far, for ``/diagnostics``."""
        with self._listener.lock:
            subscriptions = set(self._listener.subscriptions)
        forwards = [f for f in self.forwards.values() if f is not None]
        left_out = sorted(t for t, f in self.forwards.items() if f is None)
        clients = established_connections(self.port)
        r = Report(values={
            "address": f"ws://{self.params.config.host}:{self.port}",
            "clients connected": "unknown" if clients is None else clients,
            "clients subscribed": len({client for client, _ in subscriptions}),
            "subscriptions": len(subscriptions), "topics advertised": len(forwards),
            "topics not forwarded": ", ".join(left_out) or "none",
            "messages forwarded": sum(f.sent for f in forwards),
            "messages decimated": sum(f.decimated for f in forwards),
            "messages with no subscriber": sum(f.unheard for f in forwards),
            "time": "sim" if self.sim_time else "wall"})
        if self._closed:
            r.worse(ERROR, "the server is stopped")
        elif left_out:
            r.worse(WARN, f"not forwarding {', '.join(left_out)}: no message definition")
        else:
            r.message = (f"{'?' if clients is None else clients} clients connected, "
                         f"{len(subscriptions)} subscriptions")
        return r

    def close(self) -> None:
        """Stop the server (clients see it close)."""
        with self._server_lock:
            if not self._closed:
                self._closed = True
                self.server.stop()

    def destroy_node(self) -> None:
        if self._sim_clock is not None:
            self._sim_clock.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``pam-arm-bridge``."""
    if answer_help("pam-arm-bridge", __doc__, BridgeConfig, args):
        return 0
    return run(lambda context: [BridgeNode(context=context)], args)


if __name__ == "__main__":
    raise SystemExit(main())
