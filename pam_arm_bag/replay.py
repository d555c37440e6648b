"""The replay node ``pam_arm_replay`` (console script ``pam-arm-replay``): a bag back onto the
graph with its original timing, like ``ros2 bag play``.

::

    pam-arm-replay BAG [--rate R] [--loop] [--topics T ...] [--start-offset S]
                       [--clock [HZ]] [--delay S] [--wait-for-subscribers [S]]
                       [--start-paused] [--ros-args -r /joint_states:=/arm2/joint_states ...]

``BAG`` is a bag folder or a bare ``.mcap``, ours or any rosbag2 MCAP bag. Each message is
published, as the serialized bytes in the bag (never decoded), when the wall clock has
advanced ``(log_time - first) / rate`` since the start; messages come in log-time order.
Publishers take the QoS the recorded publishers offered (rosbag2's
``adapt_offer_to_recorded_offers``, history KEEP_LAST(1000)). ``--clock HZ`` publishes
``/clock`` with the bag time at HZ instead of replaying the recorded ``/clock``; a recorded
``/clock`` (a sim-time bag) is otherwise replayed like any topic, which drives sim-time nodes
at the bag's timeline. The standard ``--ros-args`` apply to the node and its publishers
(``-r`` remaps the bag's topics). The services ``~/pause`` and ``~/resume``
(std_srvs/Trigger) pause and resume the playback, as ``ros2 bag play``'s do; with
``--start-paused`` it waits for ``~/resume`` before the first message (what a test or a
tool does to start a replay exactly when its subscribers are ready). A missing, empty,
truncated or foreign file prints one line and exits with code 1.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.utilities import remove_ros_args
from std_srvs.srv import Trigger

from pam_arm_bag.errors import BagError
from pam_arm_bag.playback import Stopped, Timeline, prefetched
from pam_arm_bag.reader import BagReader
from pam_arm_common.names import CLOCK, MODES, PLANT_NODE, REALTIME, TOPIC_TYPES
from pam_arm_common.ros.clocks import wall_timer
from pam_arm_common.ros.messages import message_class, topic_class
from pam_arm_common.ros.process import run
from pam_arm_common.ros.qos import adapt_offer_to_recorded_offers
from pam_arm_common.usage import Parser

__all__ = ["ReplayNode", "replayed_topics", "main"]

#: Publisher history for replay (1 s at 1 kHz): a reliable publisher drops what a lagging
#: subscriber has not acknowledged once its history is full, so keep plenty.
REPLAY_DEPTH = 1000


@dataclass
class ReplayStats:
    """What one :meth:`ReplayNode.play` did. ``lateness`` [ns]: publish time minus due time of
    each message (the replay's own timing error, for the benchmark).
    """

    published: dict[str, int] = field(default_factory=dict)
    lateness: list[int] = field(default_factory=list)
    loops: int = 0


def replayed_topics(reader: BagReader, topics: Iterable[str] | None) -> set[str] | None:
    """The bag's topics named in ``topics`` (leading ``/`` optional; None = all: None);
    ValueError for a name the bag does not have.
    """
    if topics is None:
        return None
    wanted = {t if t.startswith("/") else "/" + t for t in topics}
    if unknown := wanted - set(reader.topics):
        raise ValueError(f"not in the bag: {', '.join(sorted(unknown))}; it has "
                         f"{', '.join(sorted(reader.topics))}")
    return wanted


def recorded_mode(reader: BagReader) -> str:
    """The ``mode`` parameter the bag's plant ran with, or ``realtime`` if none is stored."""
    for node, values in sorted(reader.parameters().items()):
        if node.rpartition("/")[2] == PLANT_NODE and values.get("mode") in MODES:
            return values["mode"]
    return REALTIME


class ReplayNode(Node):
    """Publishes a bag's messages with their timing (see the module docstring).

    Played in the caller's thread by :meth:`play`, or in a thread of its own by :meth:`start`
    while an executor spins the node (the console script, on
    :func:`pam_arm_common.ros.process.run`), as ``ros2 bag play`` has its own playing thread.

    Parameters
    ----------
    reader : the open bag.
    topics : topic names to replay (leading ``/`` optional); None = all.
    rate : playback speed factor (2 = twice as fast).
    start_offset : skip this much of the bag's start [s].
    clock_hz : publish ``/clock`` at this rate [Hz] with the bag time (0 = no).
    loop : start again at the end, until stopped.
    paused : start paused (``~/resume`` starts the playback).
    node_name : the node's name (``-r __node:=...`` renames it too).
    kwargs : for :class:`rclpy.node.Node` (``context=``, ``cli_args=`` …).
    """

    def __init__(self, reader: BagReader, *, topics: list[str] | None = None, rate: float = 1.0,
                 start_offset: float = 0.0, clock_hz: float = 0.0, loop: bool = False,
                 paused: bool = False, node_name: str = "pam_arm_replay", **kwargs: Any) -> None:
        if not rate > 0.0:
            raise ValueError(f"rate = {rate}: must be > 0")
        if start_offset < 0.0:
            raise ValueError(f"start offset = {start_offset}: must be >= 0")
        wanted = replayed_topics(reader, topics)  # before the node exists: none left half-made
        super().__init__(node_name, **kwargs)
        # A replay stands in for the plant that made the bag, so it tells a controller the
        # time mode of that run, as the plant would (a bag of no pam-arm plant: realtime).
        self.declare_parameter("mode", recorded_mode(reader), ParameterDescriptor(
            description="the time mode of the plant that made the bag", read_only=True))
        self.paused = paused
        self.create_service(Trigger, "~/pause", self._on_pause)
        self.create_service(Trigger, "~/resume", self._on_resume)
        self.reader = reader
        self.rate = rate
        self.loop = loop
        self.clock_hz = clock_hz
        self._publishers_by_topic = self._create_publishers(wanted)
        self.clock_pub = None
        if clock_hz > 0:
            self.clock_pub = self.create_publisher(
                topic_class(CLOCK), CLOCK, QoSProfile(depth=REPLAY_DEPTH,
                                                      reliability=ReliabilityPolicy.RELIABLE,
                                                      durability=DurabilityPolicy.VOLATILE))
        start = reader.start_time or 0
        self.first = start + round(start_offset * 1e9)
        #: Completes when the playback :meth:`start` began has ended.
        self.finished = Future()
        self.failure: BaseException | None = None  #: what ended that playback, if it failed
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None
        self._watch = None

    def _create_publishers(self, wanted: set[str] | None) -> dict[str, Any]:
        """One publisher per replayed topic, with the QoS its recorded publishers offered."""
        publishers = {}
        for name, info in sorted(self.reader.topics.items()):
            if wanted is not None and name not in wanted:
                continue
            if self.clock_hz > 0 and info.type == TOPIC_TYPES[CLOCK]:
                continue  # the player's clock replaces the recorded one
            try:
                cls = message_class(info.type)
            except LookupError as exc:
                self.get_logger().warning(f"not replaying {name}: {exc}")
                continue
            qos = adapt_offer_to_recorded_offers(info.offered_qos_profiles)
            qos.depth = REPLAY_DEPTH
            publishers[name] = self.create_publisher(cls, name, qos)
        return publishers

    def _on_pause(self, request, response):
        response.success, response.message = True, "paused" if not self.paused else "was paused"
        self.paused = True
        return response

    def _on_resume(self, request, response):
        response.success, response.message = True, "resumed" if self.paused else "was playing"
        self.paused = False
        return response

    def wait_for_subscribers(self, timeout: float, should_stop: Callable[[], bool]) -> bool:
        """Wait until every publisher has a subscriber matched, up to ``timeout`` [s]."""
        pubs = list(self._publishers_by_topic.values())
        end = time.monotonic() + timeout
        while not all(p.get_subscription_count() > 0 for p in pubs):
            if should_stop() or time.monotonic() >= end:
                return False
            time.sleep(0.01)
        return True

    def play(self, should_stop: Callable[[], bool] = lambda: False,
             spin: Callable[[float], Any] = time.sleep) -> ReplayStats:
        """Publish the bag (again and again with ``loop``) until done or ``should_stop()``.

        ``spin(seconds)`` waits while serving the node's services (e.g. an executor's
        ``spin_once``) when no executor spins the node meanwhile; it is called only for waits
        longer than a few ms, so that the timing of the messages does not depend on it.
        """
        stats = ReplayStats()
        while not should_stop():
            if not self._play_once(stats, should_stop, spin):
                break
            stats.loops += 1
            if not self.loop:
                break
        return stats

    def _play_once(self, stats: ReplayStats, should_stop, spin) -> bool:
        pubs = self._publishers_by_topic
        if not pubs and self.clock_pub is None:
            return False
        rate, first = self.rate, self.first
        messages = prefetched(self.reader.messages(list(pubs), start=first), should_stop)
        try:
            head = list(itertools.islice(messages, 1))  # read before the clock starts
            timeline = Timeline(first, rate, self.clock_pub, self.clock_hz,
                                lambda: self.paused, should_stop, spin)
            for msg in itertools.chain(head, messages):
                due_rel = round((msg.log_time - first) / rate)
                timeline.publish_clock_until(due_rel)
                timeline.wait_until(due_rel)
                pubs[msg.topic].publish(msg.data)
                stats.lateness.append(timeline.lateness(due_rel))
                stats.published[msg.topic] = stats.published.get(msg.topic, 0) + 1
            if self.reader.end_time is not None:
                timeline.publish_clock_until(round((self.reader.end_time - first) / rate))
        except Stopped:
            return False
        finally:
            messages.close()
        return True

    # playing in a thread of its own
    def start(self, *, wait_for_subscribers: float = 0.0, delay: float = 0.0) -> None:
        """Play in a thread once the node spins: first wait (at most ``wait_for_subscribers``
        [s]) until every topic has a subscriber, then ``delay`` [s]. :attr:`finished`
        completes, in the executor's thread, when the playback has ended; :meth:`close` stops
        it.
        """
        self._watch = wall_timer(self, 0.05, lambda: self._check_thread(wait_for_subscribers,
                                                                        delay))

    def _stopped(self) -> bool:
        return self._halt.is_set() or not self.context.ok()

    def _check_thread(self, wait_for_subscribers: float, delay: float) -> None:
        if self._thread is None and not self._halt.is_set():
            self._thread = threading.Thread(target=self._play_in_thread, name="replay",
                                            args=(wait_for_subscribers, delay), daemon=True)
            self._thread.start()
        elif self._thread is not None and not self._thread.is_alive():
            self._watch.cancel()
            if not self.finished.done():
                self.finished.set_result(True)

    def _play_in_thread(self, wait_for_subscribers: float, delay: float) -> None:
        try:
            if wait_for_subscribers and not self.wait_for_subscribers(wait_for_subscribers,
                                                                      self._stopped):
                self.get_logger().warning("not every topic has a subscriber; playing anyway")
            self._halt.wait(delay)
            self._log(self.play(self._stopped))
        except BaseException as exc:  # handed to whoever started it (see main)
            self.failure = exc

    def _log(self, stats: ReplayStats) -> None:
        total = sum(stats.published.values())
        late = sorted(stats.lateness)
        p50 = late[len(late) // 2] / 1e3 if late else 0.0
        p99 = late[min(len(late) - 1, int(len(late) * 0.99))] / 1e3 if late else 0.0
        self.get_logger().info(f"published {total} messages on {len(stats.published)} topics"
                               f"{' (stopped)' if self._stopped() else ''}; lateness p50 "
                               f"{p50:.0f} µs, p99 {p99:.0f} µs")

    def close(self) -> None:
        """Stop the playback :meth:`start` began and wait for its thread (idempotent)."""
        self._halt.set()
        if self._thread is not None:
            self._thread.join()

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """The replay's own options (``argv`` without the ``--ros-args`` part)."""
    p = Parser(prog="pam-arm-replay", description=(
        "Publish a rosbag2 MCAP bag (folder or .mcap) with its original timing. ROS options "
        "after --ros-args (e.g. -r /joint_states:=/arm2/joint_states)."))
    p.add_argument("bag", help="bag folder or .mcap file")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor (default 1)")
    p.add_argument("-l", "--loop", action="store_true", help="play again at the end, until stopped")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="start this many seconds into the bag")
    p.add_argument("--clock", type=float, nargs="?", const=40.0, default=0.0, metavar="HZ",
                   help="publish /clock with the bag time at HZ (default 40) instead of the "
                        "recorded /clock")
    p.add_argument("-d", "--delay", type=float, default=0.0, metavar="S",
                   help="wait this long before playing [s]")
    p.add_argument("--wait-for-subscribers", type=float, nargs="?", const=10.0, default=0.0,
                   metavar="S", help="before playing, wait until every topic has a subscriber "
                                     "(at most S seconds, default 10)")
    p.add_argument("--start-paused", action="store_true",
                   help="wait for the ~/resume service (std_srvs/Trigger) before playing")
    opts = p.parse_args(argv)
    if not opts.rate > 0:
        p.error(f"--rate {opts.rate}: must be > 0")
    for option, value in (("--start-offset", opts.start_offset), ("--clock", opts.clock),
                          ("--delay", opts.delay),
                          ("--wait-for-subscribers", opts.wait_for_subscribers)):
        if not (math.isfinite(value) and value >= 0):
            p.error(f"{option} {value}: must be a finite number >= 0")
    return opts


def main(args: list[str] | None = None) -> int:
    """Run the replay (see the module docstring) on :func:`pam_arm_common.ros.process.run`,
    until the bag is played or SIGINT / SIGTERM; returns the exit code.
    """
    argv = list(sys.argv[1:] if args is None else args)
    opts = parse_arguments(remove_ros_args(["pam-arm-replay", *argv])[1:])
    try:
        reader = BagReader(opts.bag)
        replayed_topics(reader, opts.topics)
        if opts.start_offset and opts.start_offset * 1e9 > reader.duration:
            raise ValueError(f"--start-offset {opts.start_offset:g}: past the end of the bag, "
                             f"{reader.duration / 1e9:.3f} s long: nothing to play")
    except (BagError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # The bag is read ahead by a thread; hand the interpreter over often, so that the player
    # wakes on time rather than after the reader's 5 ms default time slice.
    sys.setswitchinterval(0.0005)
    made: list[ReplayNode] = []

    def build(context) -> list[Node]:
        node = ReplayNode(reader, topics=opts.topics, rate=opts.rate,
                          start_offset=opts.start_offset, clock_hz=opts.clock, loop=opts.loop,
                          paused=opts.start_paused, context=context)
        node.start(wait_for_subscribers=opts.wait_for_subscribers, delay=opts.delay)
        made.append(node)
        return made

    with reader:
        code = run(build, ["pam-arm-replay", *argv])
    failure = made[0].failure if made else None
    if isinstance(failure, BagError):  # a chunk that cannot be read, met while playing
        print(f"pam-arm-replay: error: {failure}", file=sys.stderr)
        return 1
    if failure is not None:
        raise failure
    return code


if __name__ == "__main__":
    sys.exit(main())
