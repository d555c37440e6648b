"""A bag served to Foxglove, with Foxglove's playback bar (``pam-arm replay --live BAG``).

::

    pam-arm replay --live BAG [--port P] [--host H] [--rate R] [--max-rate HZ]
                              [--topics T ...] [--start-paused]

A Foxglove WebSocket server (foxglove-sdk, subprotocol ``foxglove.sdk.v1``) with the
PlaybackControl capability over the bag's time range and the Time capability: one channel per
topic of the bag, with the bag's schema (``ros2msg``, the full definition) and its messages as
recorded (CDR bytes, never decoded), log time the bag's. The messages come on the bag's own
timeline, from where Foxglove's playback bar puts it: play, pause, seek and speed. A seek
first sends, for each topic, its newest message in the second up to the time sought (what a
panel shows at that time, paused or not), then plays on from there. The server's time follows
the playback (every 50 ms of wall time while playing). Each topic is decimated to ``max_rate``
messages a second of wall time, as the bridge does; the first after a seek always goes. At
the end it reports Ended and keeps serving: play starts again from the beginning. A bag with
``/joint_states`` and no ``/arm_markers`` gets them drawn from its ``/joint_states``,
``/reference`` and ``/delta_p`` (at most 30 a second of wall time, as the bridge draws them),
so that the layout's 3D panel shows the arm.

Nothing goes onto a ROS graph: ``pam-arm-replay`` does that. The timeline is a
:class:`pam_arm_live.playhead.Playhead`; the bag is read by :class:`pam_arm_bag.BagReader`.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Iterator

import foxglove
from foxglove.websocket import (
    Capability,
    PlaybackCommand,
    PlaybackState,
    PlaybackStatus,
    ServerListener,
    StatusLevel,
)
from rclpy.serialization import serialize_message

from pam_arm_bag.errors import BagError
from pam_arm_bag.reader import BagMessage, BagReader
from pam_arm_bag.replay import replayed_topics
from pam_arm_common.msgdefs import message_definition
from pam_arm_common.names import ARM_MARKERS, DELTA_P, JOINT_STATES, REFERENCE
from pam_arm_common.usage import Parser
from pam_arm_live.marker_msgs import arm_markers
from pam_arm_live.playhead import Playhead

__all__ = ["BagServer", "main", "parse_arguments"]

TIME_PERIOD_NS = 50_000_000  #: the server's time is sent this often while playing [ns, wall]
FRAME_NS = 1_000_000_000  #: a seek sends each topic's newest message of this much before it
MARKERS_PERIOD_NS = round(1e9 / 30)  #: arm_markers drawn at most this often [ns, wall]
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
#: The topics the arm is drawn from (a bag of the root namespace), in arm_markers' order.
DRAWN_FROM = {"/" + JOINT_STATES: 0, "/" + REFERENCE: 1, "/" + DELTA_P: 2}


class _Listener(ServerListener):
    def __init__(self, player: BagServer) -> None:
        self.player = player

    def on_playback_control_request(self, request):
        return self.player.control(request)


class BagServer:
    """Serves ``reader``'s bag on ``host``:``port`` (0 = any free port: :attr:`port`) and plays
    it in a thread of its own until :meth:`close`. ``speed``: the initial playback speed;
    ``max_rate``: per-topic decimation [Hz of wall time], 0 = every message; ``topics``: the
    topics to serve (None = all); ``paused``: wait for Foxglove's play.

    :attr:`sent` counts the messages handed to the server for its subscribed clients, per
    topic; :attr:`left_out` names
    the topics that cannot be served (no definition in the bag), with why.

    Parameters
    ----------
    reader : BagReader
        The open bag to serve.
    host : str
        The address to bind.
    port : int
        The TCP port; 0 = any free one.
    speed : float
        The initial playback speed, bag seconds per wall second.
    max_rate : float
        The most messages a second [Hz of wall time] per topic; 0 = every message.
    topics : list of str, optional
        The topics to serve; None = all.
    paused : bool
        Start paused, waiting for Foxglove's play.
    """

    def __init__(self, reader: BagReader, *, host: str = "127.0.0.1", port: int = 8765,
                 speed: float = 1.0, max_rate: float = 100.0, topics: list[str] | None = None,
                 paused: bool = False) -> None:
        if max_rate < 0:
            raise ValueError(f"max rate {max_rate}: must be >= 0")
        self.reader = reader
        start, end = reader.start_time or 0, reader.end_time or 0
        self._cond = threading.Condition()
        self.playhead = Playhead(start, end, speed, playing=not paused, wall=time.monotonic_ns())
        self.ended = False
        self._seek_to: int | None = start  # the first thing the player does: a seek to start
        self._stop = False
        self._period = round(1e9 / max_rate) if max_rate > 0 else 0
        self._next: dict[str, int] = {}
        self._next_time = 0  # wall time [ns] from which the server's time is sent again
        self.sent: dict[str, int] = {}
        self.left_out: dict[str, str] = {}
        self.failure: BagError | None = None  #: what stopped the player, if the bag did
        self._fox = foxglove.Context()
        # Channels made before the server starts are known to it when a client subscribes.
        self.channels = self._channels(replayed_topics(reader, topics))
        self._drawn: list[bytes | None] = [None, None, None]
        self._next_markers = 0
        self.markers = self._markers_channel()
        self.server = foxglove.start_server(
            name=f"pam-arm replay {reader.path.name}", host=host, port=port,
            capabilities=[Capability.Time], server_listener=_Listener(self),
            supported_encodings=["cdr"], playback_time_range=(start, end), context=self._fox)
        self.port = self.server.port
        self._thread = threading.Thread(target=self._play, name="bag-player", daemon=True)
        self._thread.start()

    def _channels(self, wanted: set[str] | None) -> dict[str, foxglove.Channel]:
        channels = {}
        for name, info in sorted(self.reader.topics.items()):
            if wanted is not None and name not in wanted:
                continue
            if not info.definition_encoding or not info.type:
                self.left_out[name] = "no message definition in the bag"
                continue
            schema = foxglove.Schema(name=info.type, encoding=info.definition_encoding,
                                     data=info.definition.encode())
            channels[name] = foxglove.Channel(name, schema=schema, context=self._fox,
                                              message_encoding=info.serialization_format)
            self.sent[name] = 0
        return channels

    def _markers_channel(self) -> foxglove.Channel | None:
        if "/" + JOINT_STATES not in self.channels or "/" + ARM_MARKERS in self.reader.topics:
            return None
        encoding, text = message_definition(MARKERS_TYPE)
        schema = foxglove.Schema(name=MARKERS_TYPE, encoding=encoding, data=text.encode())
        return foxglove.Channel("/" + ARM_MARKERS, schema=schema, message_encoding="cdr",
                                context=self._fox)

    # -- the playback bar (the server's thread) ----------------------------------------------
    def control(self, request) -> PlaybackState:
        """Apply a playbackControlRequest: speed, then seek, then play or pause; the answer is
        the state then in force. A speed that is not > 0 is refused with a status message.
        """
        with self._cond:
            wall = time.monotonic_ns()
            error = None
            try:
                self.playhead.set_speed(request.playback_speed, wall)
            except ValueError as exc:
                error = str(exc)
            seek = request.seek_time
            if seek is None and self.ended and request.playback_command == PlaybackCommand.Play:
                seek = self.playhead.start  # play after the end: from the beginning
            if seek is not None:
                self._seek_to = self.playhead.seek(seek, wall)
                self.ended = False
            if request.playback_command == PlaybackCommand.Play and not self.ended:
                self.playhead.play(wall)
            else:
                self.playhead.pause(wall)
            state = self._state(wall, request.request_id, seek is not None)
            self._cond.notify_all()
        if error:
            self.server.publish_status(error, StatusLevel.Error)
        return state

    def _state(self, wall: int, request_id: str | None, did_seek: bool) -> PlaybackState:
        status = (PlaybackStatus.Ended if self.ended else
                  PlaybackStatus.Playing if self.playhead.playing else PlaybackStatus.Paused)
        return PlaybackState(status=status, current_time=self.playhead.at(wall),
                             playback_speed=self.playhead.speed, did_seek=did_seek,
                             request_id=request_id)

    # -- the player (its own thread) ---------------------------------------------------------
    def _play(self) -> None:
        try:
            self._play_bag()
        except BagError as exc:  # a chunk that cannot be read, met while playing
            self.failure = exc
            self.server.publish_status(f"cannot play on: {exc}", StatusLevel.Error)

    def _play_bag(self) -> None:
        messages: Iterator[BagMessage] = iter(())
        pending: BagMessage | None = None
        while True:
            with self._cond:
                if self._stop:
                    return
                seek, self._seek_to = self._seek_to, None
            if seek is not None:
                self._frame(seek)
                messages, pending = self._messages(seek + 1), None
            if pending is None:
                pending = next(messages, None)
            if pending is None:
                self._end()
            elif self._wait_until(pending.log_time):
                self._emit(pending)
                pending = None

    def _messages(self, start: int) -> Iterator[BagMessage]:
        return self.reader.messages(list(self.channels), start=start)

    def _frame(self, at: int) -> None:
        """Each topic's newest message in the second up to ``at``, oldest first."""
        newest: dict[str, BagMessage] = {}
        for msg in self.reader.messages(list(self.channels), start=max(at - FRAME_NS, 0),
                                        stop=at + 1):
            newest[msg.topic] = msg
        self._next.clear()
        self._next_markers = 0
        self._drawn = [None, None, None]  # what the arm is drawn from: the frame's, all of it
        for topic, slot in DRAWN_FROM.items():
            if topic in newest:
                self._drawn[slot] = newest[topic].data
        for msg in sorted(newest.values(), key=lambda m: m.log_time):
            self._emit(msg)
        self.server.broadcast_time(at)
        self._next_time = time.monotonic_ns() + TIME_PERIOD_NS

    def _emit(self, msg: BagMessage) -> None:
        now = time.monotonic_ns()
        slot = DRAWN_FROM.get(msg.topic)
        if slot is not None and self.markers is not None:
            self._drawn[slot] = msg.data
            if slot == 0:
                self._draw(msg.log_time, now)
        if now < self._next.get(msg.topic, 0):
            return
        self._next[msg.topic] = now + self._period
        channel = self.channels[msg.topic]
        if channel.has_sinks():
            channel.log(msg.data, log_time=msg.log_time)
            self.sent[msg.topic] += 1

    def _draw(self, log_time: int, now: int) -> None:
        if now < self._next_markers or not self.markers.has_sinks():
            return
        self._next_markers = now + MARKERS_PERIOD_NS
        markers = arm_markers(*self._drawn)
        if markers is not None:
            self.markers.log(serialize_message(markers), log_time=log_time)

    def _wait_until(self, due: int) -> bool:
        """Wait until the playhead reaches bag time ``due``, sending the time as it goes;
        False when a seek or :meth:`close` comes first. The time goes out once every
        :data:`TIME_PERIOD_NS` of wall time while playing, however many messages come between
        and whether the player waits for them or is behind.
        """
        while True:
            with self._cond:
                if self._stop or self._seek_to is not None:
                    return False
                wall = time.monotonic_ns()
                left = self.playhead.wait(due, wall)
                reached = left is not None and left <= 0
                now = self.playhead.at(wall) if self.playhead.playing else None
                if now is not None and wall >= self._next_time:
                    self._next_time = wall + TIME_PERIOD_NS
                elif reached:
                    return True
                else:
                    timeout = min(TIME_PERIOD_NS if left is None else left, TIME_PERIOD_NS)
                    if now is not None:  # playing: wake for the next time to send, too
                        timeout = min(timeout, self._next_time - wall)
                    self._cond.wait(timeout / 1e9)
                    continue
            self.server.broadcast_time(now)
            if reached:
                return True

    def _end(self) -> None:
        """The bag is played: say so, and wait for a seek (or a play, which is one)."""
        with self._cond:
            wall = time.monotonic_ns()
            self.playhead.seek(self.playhead.end, wall)
            self.playhead.pause(wall)
            self.ended = True
            state = self._state(wall, None, False)
        self.server.broadcast_time(state.current_time)
        self.server.broadcast_playback_state(state)
        with self._cond:
            while not self._stop and self._seek_to is None:
                self._cond.wait()

    def close(self) -> None:
        """Stop playing and stop the server (clients see it close)."""
        with self._cond:
            if self._stop:
                return
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout=10)
        self.server.stop()


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """The options of ``pam-arm replay --live``, checked: a bad one is refused."""
    p = Parser(prog="pam-arm replay --live", description=(
        "Serve a rosbag2 MCAP bag (folder or .mcap) to Foxglove over its WebSocket protocol, "
        "with play, pause, seek and speed from Foxglove's playback bar."))
    p.add_argument("bag", help="bag folder or .mcap file")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0 = any)")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="initial speed (default 1)")
    p.add_argument("--max-rate", type=float, default=100.0, metavar="HZ",
                   help="most messages a second per topic, of wall time (default 100; 0 = all)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="serve only these topics")
    p.add_argument("--start-paused", action="store_true", help="wait for Foxglove's play")
    opts = p.parse_args(argv)
    if not opts.rate > 0:
        p.error(f"--rate {opts.rate}: must be > 0")
    if opts.max_rate < 0:
        p.error(f"--max-rate {opts.max_rate}: must be >= 0")
    return opts


def main(argv: list[str] | None = None) -> int:
    """Serve the bag until SIGINT or SIGTERM; 2 for a bag that cannot be read at the start or
    a port that cannot be bound, 1 for a bag that fails while playing, each with one line.
    """
    opts = parse_arguments(list(sys.argv[1:] if argv is None else argv))
    try:
        reader = BagReader(opts.bag)
        replayed_topics(reader, opts.topics)
    except (BagError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        player = BagServer(reader, host=opts.host, port=opts.port, speed=opts.rate,
                           max_rate=opts.max_rate, topics=opts.topics, paused=opts.start_paused)
    except RuntimeError as exc:  # the port is taken, the address is not this host's
        print(f"error: cannot serve on {opts.host}:{opts.port}: "
              f"{str(exc).strip() or type(exc).__name__}", file=sys.stderr)
        return 2
    # Set before the start line: whoever reads it may interrupt at once.
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    for topic, why in player.left_out.items():
        print(f"pam-arm replay: not serving {topic}: {why}", file=sys.stderr)
    print(f"pam-arm replay: {reader.path} on ws://{opts.host}:{player.port} "
          f"({len(player.channels)} topics, {reader.duration / 1e9:.3f} s, "
          f"{'paused' if opts.start_paused else 'playing'})", file=sys.stderr, flush=True)
    try:
        while not stop.wait(0.2) and player.failure is None:
            pass
    finally:
        player.close()
    if player.failure is not None:  # as pam-arm-replay: a chunk that cannot be read ends it
        print(f"error: {player.failure}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
