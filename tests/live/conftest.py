"""What the live tests share: a lockstep graph with a bridge, spun in a thread of the test,
and a Foxglove WebSocket client written from the protocol's spec (foxglove/ws-protocol,
docs/spec.md) on ``websockets``: JSON text messages with an ``op``, binary messages whose
first byte is the opcode."""

from __future__ import annotations

import contextlib
import json
import struct
import threading
import time

import pytest
from rclpy.experimental import EventsExecutor
from websockets.sync.client import connect

from pam_arm import graph
from pam_arm_live.bridge import BridgeNode

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1  # binary opcode: uint32 subscription id, uint64 log time [ns], payload
TIME = 2  # binary opcode: uint64 timestamp [ns]
PLAYBACK_STATE = 5  # binary opcode: status, current time, speed, did seek, request id
PLAYBACK_CONTROL_REQUEST = 3  # client binary opcode: command, speed, seek, request id
STATUS = {0: "playing", 1: "paused", 2: "buffering", 3: "ended"}  # playbackState.status
COMMANDS = {"play": 0, "pause": 1}  # playbackControlRequest.playbackCommand


class Client:
    """A protocol client: every message received is kept, in order, by kind."""

    def __init__(self, port: int, subprotocols: tuple[str, ...] = (SUBPROTOCOL,)) -> None:
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(
            connect(f"ws://127.0.0.1:{port}", subprotocols=list(subprotocols)))
        self.text: list[dict] = []
        self.data: list[tuple[int, int, bytes]] = []  # (subscription, log time, payload)
        self.times: list[int] = []
        self.states: list[dict] = []  # playbackState messages, in order
        self.channels: dict[str, dict] = {}
        self._next_id = 0

    def send(self, op: str, **fields) -> None:
        self.ws.send(json.dumps({"op": op, **fields}))

    def pump(self, until, timeout: float = 30.0):
        """Receive until ``until()`` is true (checked after each message, and every 0.1 s for
        a condition on the server's side); returns it."""
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError("the bridge did not send what the test waits for")
            try:
                message = self.ws.recv(timeout=min(left, 0.1))
            except TimeoutError:
                continue
            if isinstance(message, str):
                d = json.loads(message)
                self.text.append(d)
                if d["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in d["channels"]})
            elif message[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", message, 1)
                self.data.append((sub, log_time, bytes(message[13:])))
            elif message[0] == TIME:
                self.times.append(struct.unpack_from("<Q", message, 1)[0])
            elif message[0] == PLAYBACK_STATE:
                self.states.append(_playback_state(message))
        return until()

    def ops(self, op: str, **match) -> list[dict]:
        return [d for d in self.text if d["op"] == op
                and all(d.get(k) == v for k, v in match.items())]

    def subscribe(self, topic: str) -> int:
        """Subscribe to a topic being published, and wait for its first message.

        A subscription sent right after a channel's advertisement was seen to be dropped by
        foxglove-sdk 0.30 ("unknown channel": the server advertises a new channel to its
        clients before it knows the channel itself), so it is sent again (under a new id)
        until data comes. The retry only bounds a race in the server; what the tests check
        does not depend on when data starts."""
        self.pump(lambda: topic in self.channels)
        channel = self.channels[topic]["id"]
        for _ in range(15):
            self._next_id += 1
            sub = self._next_id
            self.send("subscribe", subscriptions=[{"id": sub, "channelId": channel}])
            try:
                self.pump(lambda: any(d[0] == sub for d in self.data), timeout=2.0)
                return sub
            except AssertionError:
                self.send("unsubscribe", subscriptionIds=[sub])
        raise AssertionError(f"the bridge never sent {topic}")

    def parameters(self, names: list[str]) -> dict:
        """getParameters, waiting for the answer with our id: name → value."""
        return self._answered("getParameters", parameterNames=names)

    def set_parameters(self, values: dict) -> dict:
        """setParameters with an id, waiting for the answer with that id: name → value."""
        return self._answered("setParameters", parameters=[
            {"name": n, "value": v} for n, v in values.items()])

    def _answered(self, op: str, **fields) -> dict:
        self._next_id += 1
        rid = f"{op}{self._next_id}"
        self.send(op, id=rid, **fields)
        self.pump(lambda: self.ops("parameterValues", id=rid))
        answer = self.ops("parameterValues", id=rid)[0]
        return {p["name"]: p.get("value") for p in answer["parameters"]}

    def control(self, command: str, speed: float, seek: int | None, request_id: str) -> dict:
        """A playbackControlRequest (``command`` "play" or "pause", ``seek`` [ns] or None);
        waits for the playbackState answering it, and returns it."""
        rid = request_id.encode()
        self.ws.send(struct.pack("<BBfBQI", PLAYBACK_CONTROL_REQUEST, COMMANDS[command], speed,
                                 seek is not None, seek or 0, len(rid)) + rid)
        self.pump(lambda: [s for s in self.states if s["request_id"] == request_id])
        return next(s for s in self.states if s["request_id"] == request_id)

    def close(self) -> None:
        self._stack.close()


def _playback_state(message: bytes) -> dict:
    status, current, speed, did_seek, n = struct.unpack_from("<BQfBI", message, 1)
    rid = bytes(message[19:19 + n]).decode()
    return {"status": STATUS[status], "current_time": current, "speed": speed,
            "did_seek": bool(did_seek), "request_id": rid or None}


class LiveGraph:
    """The bridge and a lockstep graph (running on) in one context, spun in a thread; with
    ``bridge_parameters`` None, the graph alone (for a bridge of its own process)."""

    def __init__(self, context, probe, bridge_parameters=(), parameters=None) -> None:
        self.bridge = (None if bridge_parameters is None else
                       BridgeNode(context=context, parameter_overrides=list(bridge_parameters)))
        self.probe = probe
        self.nodes = graph.build(context, parameters or {"pam_arm_sim": {"mode": "lockstep"}})
        self.executor = EventsExecutor(context=context)
        for node in [self.bridge, probe, *self.nodes]:
            if node is not None:
                self.executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def node(self, name: str):
        return next(n for n in self.nodes if n.get_name() == name)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        if self.bridge is not None:
            self.bridge.close()
        for node in [*self.nodes, self.probe, self.bridge]:
            if node is not None:
                node.destroy_node()


@pytest.fixture
def live(context, make_probe, params):
    """``live(**bridge_parameters)``: a :class:`LiveGraph` on port 0, stopped after the test."""
    made = []

    def make(**bridge_parameters):
        g = LiveGraph(context, make_probe(), params(port=0, **bridge_parameters))
        made.append(g)
        return g

    yield make
    for g in made:
        g.stop()


@pytest.fixture
def graph_alone(context, make_probe):
    """``graph_alone()``: a :class:`LiveGraph` with no bridge (a bridge of its own process
    serves it), stopped after the test."""
    made = []

    def make():
        made.append(LiveGraph(context, make_probe(), bridge_parameters=None))
        return made[-1]

    yield make
    for g in made:
        g.stop()


@pytest.fixture
def client():
    """``client(port)``: a protocol :class:`Client`, closed after the test."""
    made = []

    def make(port: int, subprotocols: tuple[str, ...] = (SUBPROTOCOL,)) -> Client:
        c = Client(port, subprotocols)
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()
