"""The recorder node ``pam_arm_recorder`` (console script ``pam-arm-record``): the graph's
topics into a rosbag2 MCAP bag, with the nodes' parameters.

It does what ``ros2 bag record -s mcap --storage-preset-profile zstd_fast`` does, in Python:

- raw subscriptions (the serialized CDR is written as received, never decoded), created for
  every topic found by discovery (re-checked every 0.1 s, rosbag2's polling interval) or for
  the topics of the ``topics`` parameter, plus ``/clock`` and ``/parameter_events`` always;
  hidden topics (a ``_`` component) are left out, as ``ros2 bag record -a`` does;
- the graph's own topics (``joint_states``, ``reference``, ``delta_p``, ``controller_state``,
  ``/clock``, ``/parameter_events``) are subscribed at start, before any publisher exists, so a
  recorder started before the plant has its subscriptions matched when the run begins;
- QoS adapted to the publishers' offers as rosbag2 does (reliable / transient local only when
  all publishers are), history KEEP_LAST(``depth``), deep enough that a 1 kHz graph loses
  nothing while a chunk is compressed; the publishers' offered profiles and the type hash go
  into the bag (taken when the topic's first message arrives, so they are those of the
  publishers that sent it);
- log time = the node's clock at receipt (sim time by default: ``use_sim_time`` defaults to
  true here, so a lockstep run is on the simulation's timeline; with ``use_sim_time:=false``
  the middleware's receive time, like rosbag2), publish time = the source timestamp;
- every node's parameters, read through its parameter services when it appears and updated
  from ``/parameter_events``, stored as snapshots (see :mod:`pam_arm_bag.parameters`);
- SIGINT and SIGTERM close a valid bag; after SIGKILL, ``pam-arm bag reindex`` recovers it.

Parameters (:class:`RecorderConfig`): ``output`` (string, the bag folder to create; empty =
``pam_arm_<date-time>`` in the working directory; refuses to overwrite), ``topics`` (string[];
empty = all), ``depth`` (int, subscription history), and ``use_sim_time`` (bool, default true).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from pam_arm_bag.errors import BagError
from pam_arm_bag.peer_parameters import PeerParameters
from pam_arm_bag.writer import BagWriter
from pam_arm_common.diagnostics import WARN, Report
from pam_arm_common.names import CLOCK, RECORDER_NODE, TOPIC_TYPES
from pam_arm_common.ros.diagnostics import Diagnostics
from pam_arm_common.ros.internals import deliver_message_info
from pam_arm_common.ros.messages import message_class
from pam_arm_common.ros.parameters import ConfigParameters, use_sim_time_by_default
from pam_arm_common.ros.process import StartupError, run
from pam_arm_common.ros.qos import adapt_request_to_offers, qos_from_profile
from pam_arm_common.schema import Config, parameter
from pam_arm_common.usage import answer_help

__all__ = ["RecorderNode", "RecorderConfig", "main"]

#: ROS's own topic of parameter changes (every node publishes on it).
PARAMETER_EVENTS = "/parameter_events"

#: The pam-arm graph's topics and their types, subscribed before discovery sees them.
#: Relative names resolve in the recorder's namespace, like the nodes' own.
GRAPH_TOPICS = {**TOPIC_TYPES, PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent"}
#: Always recorded, whatever ``topics`` says: they are what explains a run.
ALWAYS = (CLOCK, PARAMETER_EVENTS)

_POLL_PERIOD = 0.1  # [s] rosbag2's topic_polling_interval


@dataclass(frozen=True)
class RecorderConfig(Config):
    """The recorder's parameters (the ROS names are the contract of docs/contracts.md)."""

    output: str = parameter("", "bag folder to create (never overwritten); empty = "
                            "pam_arm_<date-time>", read_only=True)
    topics: tuple = parameter((), "topics to record (relative names resolve in this node's "
                              "namespace); empty = every topic of the graph; /clock and "
                              "/parameter_events always", item=str, read_only=True)
    depth: int = parameter(1000, "history depth of each subscription [messages]", low=1,
                           read_only=True)


class _Tap:
    """A raw subscription's callback: bytes + message info straight into the bag.

    The recorder needs the message info (source and receive timestamps). rclpy 7.1.6's
    EventsExecutor calls a "with message info" callback with one ``(msg, info)`` tuple, the
    other executors with two arguments; this callable takes both forms. It declares itself as
    message-only to rclpy (one required argument), and the recorder then switches the
    subscription to "with info" (:meth:`RecorderNode._subscribe`).
    """

    __slots__ = ("recorder", "topic", "count", "gaps", "_last")

    def __init__(self, recorder: RecorderNode, topic: str) -> None:
        self.recorder = recorder
        self.topic = topic
        self.count = 0
        #: Messages missing between two received ones, by the publisher's sequence numbers
        #: (meaningful for a topic of one publisher, as each loop topic is).
        self.gaps = 0
        self._last = 0

    def __call__(self, msg, info=None) -> None:
        if info is None and type(msg) is tuple:
            msg, info = msg
        self.count += 1
        seq = (info or {}).get("publication_sequence_number") or 0
        if self._last and seq > self._last + 1:
            self.gaps += seq - self._last - 1
        self._last = seq or self._last
        self.recorder._record(self.topic, msg, info)


class RecorderNode(Node):
    """The recorder node; see the module docstring. ``kwargs`` go to :class:`rclpy.node.Node`
    (``context=``, ``parameter_overrides=``, ``namespace=`` …). Call :meth:`close` (the
    console script does) to finish the bag.
    """

    def __init__(self, node_name: str = RECORDER_NODE, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        use_sim_time_by_default(self)
        #: A bad start value is a StartupError, the node destroyed (see ConfigParameters).
        self.params = ConfigParameters(self, RecorderConfig)
        try:
            self._start()
        except BaseException:
            Node.destroy_node(self)  # no half-made node left behind (see ConfigParameters)
            raise

    def _start(self) -> None:
        cfg = self.params.config
        output = cfg.output or datetime.now().strftime("pam_arm_%Y_%m_%d-%H_%M_%S")
        requested = cfg.topics
        self.depth = cfg.depth
        self.use_sim_time = bool(self.get_parameter("use_sim_time").value)
        self._requested = {self.resolve_topic_name(t) for t in requested if t}
        if self._requested:
            self._requested.update(self.resolve_topic_name(t) for t in ALWAYS)
        self.writer = BagWriter(output)  # BagExistsError: never over an existing bag
        self.output = self.writer.folder
        self._subs: dict[str, Subscription] = {}
        self._taps: dict[str, _Tap] = {}
        self._types: dict[str, str] = {}
        self._eager: set[str] = set()  # subscribed before a publisher was seen
        self._warned: set[str] = set()
        self._me = self.get_fully_qualified_name()
        self._ros_clock = self.get_clock()
        self._peer_parameters = PeerParameters(self, self.writer, self._now)
        self._closed = False
        for name, type_name in GRAPH_TOPICS.items():
            topic = self.resolve_topic_name(name)
            if self._wanted(topic):
                self._subscribe(topic, type_name, eager=True)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(_POLL_PERIOD, self._poll, clock=self._steady)
        self._loop_topics = {self.resolve_topic_name(t) for t in GRAPH_TOPICS} - {
            self.resolve_topic_name(PARAMETER_EVENTS)}
        Diagnostics(self, "recording", self.report)
        self._snapshot_self("start")
        self._poll()
        self.get_logger().info(f"recording into {self.output} "
                               f"({'sim' if self.use_sim_time else 'wall'} time)")

    # discovery
    def _wanted(self, topic: str) -> bool:
        if self._requested:
            return topic in self._requested
        return not topic_or_service_is_hidden(topic)

    def _subscribe(self, topic: str, type_name: str, eager: bool = False) -> None:
        try:
            cls = message_class(type_name)
        except LookupError as exc:
            if topic not in self._warned:
                self._warned.add(topic)
                self.get_logger().warning(f"not recording {topic}: {exc}")
            return
        offers = [qos_from_profile(i.qos_profile)
                  for i in self.get_publishers_info_by_topic(topic)]
        qos = adapt_request_to_offers(offers, self.depth)
        self.writer.add_topic(topic, type_name, offers)
        tap = self._taps.get(topic) or _Tap(self, topic)
        sub = self.create_subscription(cls, topic, tap, qos, raw=True)
        deliver_message_info(sub)  # see _Tap
        self._subs[topic] = sub
        self._taps[topic] = tap
        self._types[topic] = type_name
        if eager and not offers:
            self._eager.add(topic)
        else:
            self._eager.discard(topic)

    def _poll(self) -> None:
        """Every 0.1 s: new topics, QoS of early subscriptions, new nodes' parameters, and a
        chunk to disk if it has been open a second.
        """
        try:
            for topic, types in self.get_topic_names_and_types():
                if not self._wanted(topic) or not types:
                    continue
                if topic not in self._subs:
                    self._subscribe(topic, types[0])
                elif topic in self._eager:
                    self._adapt_eager(topic, types[0])
            self._peer_parameters.poll()
            self.writer.poll()
        except BagError:
            raise
        except Exception as exc:  # discovery must not stop the recording
            self.get_logger().error(f"discovery failed: {exc}", throttle_duration_sec=5.0)

    def _adapt_eager(self, topic: str, type_name: str) -> None:
        """A subscription made before its publisher existed: once the publisher shows up,
        subscribe again if its type or QoS needs another request (nothing was received, so
        nothing is lost), otherwise keep it.
        """
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return
        offers = [qos_from_profile(i.qos_profile) for i in infos]
        wanted = adapt_request_to_offers(offers, self.depth)
        sub = self._subs[topic]
        same_type = type_name == self._types[topic]
        same_qos = (sub.qos_profile.reliability == wanted.reliability
                    and sub.qos_profile.durability == wanted.durability)
        if same_type and same_qos:
            self._eager.discard(topic)
            return
        if self.writer.has_messages(topic):
            self._eager.discard(topic)
            self.get_logger().warning(f"{topic}: publisher offers {type_name} / "
                                      f"{offers[0].reliability}, {offers[0].durability}, "
                                      f"which this subscription may not match")
            return
        self.destroy_subscription(sub)
        del self._subs[topic]
        self._eager.discard(topic)
        if not same_type:
            self.get_logger().warning(f"{topic} is published as {type_name}, not "
                                      f"{self._types[topic]}: recording it as {type_name}")
            self.writer.drop_topics([topic])
        self._subscribe(topic, type_name)

    # recording
    def _now(self) -> int:
        return self._ros_clock.now().nanoseconds

    def _record(self, topic: str, data: bytes, info: dict | None) -> None:
        if self._closed:
            return
        writer = self.writer
        if self.use_sim_time or info is None:
            log_time = self._now()
        else:
            log_time = info["received_timestamp"]
        publish_time = info["source_timestamp"] if info else log_time
        if not writer.has_messages(topic):
            self._first_message(topic)
        writer.write(topic, data, log_time, publish_time,
                     (info or {}).get("publication_sequence_number") or 0)
        if topic == PARAMETER_EVENTS:
            self._on_parameter_event(data, log_time)

    def _first_message(self, topic: str) -> None:
        """Freeze the topic's offered QoS and type hash from the publishers now matched."""
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return
        hashes = {str(i.topic_type_hash) for i in infos}
        type_hash = hashes.pop() if len(hashes) == 1 else None
        self.writer.update_topic(topic,
                                 offered_qos_profiles=[qos_from_profile(i.qos_profile)
                                                       for i in infos],
                                 type_description_hash=type_hash)

    # parameters
    def _snapshot_self(self, reason: str) -> None:
        values = {name: p.value for name, p in self.get_parameters_by_prefix("").items()}
        self.writer.add_parameters(self._me, values, self._now(), reason)

    def _on_parameter_event(self, data: bytes, log_time: int) -> None:
        try:
            event = deserialize_message(data, ParameterEvent)
        except Exception:  # a foreign ParameterEvent layout: recorded, not interpreted
            return
        if event.node == self._me:
            self._snapshot_self("parameter_event")
        else:
            self._peer_parameters.on_event(event, log_time)

    # closing
    @property
    def counts(self) -> dict[str, int]:
        """Messages received per topic so far."""
        return {topic: tap.count for topic, tap in self._taps.items() if tap.count}

    def report(self) -> Report:
        """Messages written, drops on the loop topics and the bag's size, for /diagnostics."""
        drops = sum(tap.gaps for topic, tap in self._taps.items() if topic in self._loop_topics)
        path = self.output / self.writer.file_name
        size = path.stat().st_size if path.exists() else 0
        r = Report(values={"bag": str(self.output), "messages written": self.writer.message_count,
                           "topics": len(self._taps), "drops on loop topics": drops,
                           "size [MB]": f"{size / 1e6:.1f}"})
        if self._closed:
            r.message = "closed"
        elif drops:
            r.worse(WARN, f"{drops} messages of the loop topics never reached the recorder")
        return r

    def close(self) -> None:
        """Finish the bag (idempotent). Topics subscribed early that never had a publisher
        are not part of the graph and are left out.
        """
        if self._closed:
            return
        self._closed = True
        self._timer.cancel()
        self.writer.drop_topics([t for t in self._eager if not self.writer.has_messages(t)])
        self.writer.close()
        counts = self.writer.topics
        self.get_logger().info(
            f"closed {self.output}: {self.writer.message_count} messages on "
            f"{sum(1 for t in counts.values() if t.message_count)} topics")

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """``pam-arm-record [--ros-args -p output:=run1 -p topics:="[joint_states, delta_p]"]``;
    runs until SIGINT or SIGTERM, then closes the bag (:func:`pam_arm_common.ros.process.run`).
    """
    if answer_help("pam-arm-record", __doc__, args=args):  # its parameters are in __doc__
        return 0

    def build(context) -> list[Node]:
        try:
            return [RecorderNode(context=context)]
        except StartupError:  # a bad parameter, said already in one line
            raise
        except Exception as exc:  # a bag that exists: one line, exit 2
            raise StartupError(f"{RECORDER_NODE}: {exc}") from None

    return run(build, args)


if __name__ == "__main__":
    sys.exit(main())
