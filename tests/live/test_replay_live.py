"""``pam-arm replay --live``: a bag served to Foxglove with its playback bar, seen by a client
speaking the protocol (foxglove/ws-protocol: playbackControlRequest, playbackState)."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from pam_arm_bag.reader import BagReader
from pam_arm_common.simtime import stamp_to_ns
from pam_arm_live.replay import TIME_PERIOD_NS, BagServer
from pam_arm_sim.model import TABLE_2

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STATES = "/joint_states"


@pytest.fixture
def served():
    """``served(**options)``: a :class:`BagServer` of the sample bag on a free port."""
    made = []

    def make(**options) -> BagServer:
        server = BagServer(BagReader(SAMPLE), port=0, **options)
        made.append(server)
        return server

    yield make
    for server in made:
        server.close()


def _subscribed(c, server, topic: str) -> int:
    """Subscribe to ``topic`` and wait until the server has the subscription."""
    c.pump(lambda: topic in c.channels)
    c.send("subscribe", subscriptions=[{"id": 1, "channelId": c.channels[topic]["id"]}])
    c.pump((server.channels.get(topic) or server.markers).has_sinks)
    return 1


def _bag_states() -> dict[int, bytes]:
    return {m.log_time: m.data for m in BagReader(SAMPLE).messages([STATES])}


def test_server_info_has_playback_over_the_bags_range_and_its_schemas(served, client):
    server = served(paused=True)
    c = client(server.port)
    reader = BagReader(SAMPLE)
    c.pump(lambda: c.ops("serverInfo") and set(reader.topics) <= set(c.channels))
    info = c.ops("serverInfo")[0]
    assert {"playbackControl", "time"} <= set(info["capabilities"])
    start, end = info["dataStartTime"], info["dataEndTime"]
    assert start["sec"] * 10**9 + start["nsec"] == reader.start_time
    assert end["sec"] * 10**9 + end["nsec"] == reader.end_time == 4_999_000_000
    for topic, recorded in reader.topics.items():
        channel = c.channels[topic]
        assert (channel["encoding"], channel["schemaName"]) == ("cdr", recorded.type)
        assert (channel["schemaEncoding"], channel["schema"]) == ("ros2msg", recorded.definition)


def test_seek_pause_rate_and_play(served, client):
    server = served(paused=True)
    c = client(server.port)
    sub = _subscribed(c, server, STATES)
    bag = _bag_states()
    target = sorted(bag)[2500]  # t = 2.5 s

    state = c.control("pause", 1.0, target, "seek")
    assert (state["status"], state["current_time"], state["did_seek"]) == ("paused", target, True)
    # Paused, the seek still shows what is at that time: the very message of the bag.
    c.pump(lambda: any(d[0] == sub and d[1] == target for d in c.data))
    payload = next(d[2] for d in c.data if d[1] == target)
    assert payload == bag[target]
    msg = TYPESTORE.deserialize_cdr(payload, "sensor_msgs/msg/JointState")
    assert stamp_to_ns(msg.header.stamp) == target
    c.pump(lambda: target in c.times)  # the server's time is the playback's
    sent = server.sent[STATES]

    # Paused: a speed change is reported, the time stands, and nothing more was sent.
    state = c.control("pause", 2.0, None, "rate")
    assert (state["status"], state["speed"], state["current_time"]) == ("paused", 2.0, target)
    assert server.sent[STATES] == sent
    assert all(d[1] <= target for d in c.data)

    state = c.control("play", 2.0, None, "play")
    assert (state["status"], state["speed"], state["did_seek"]) == ("playing", 2.0, False)
    assert state["current_time"] >= target
    c.pump(lambda: len([d for d in c.data if d[1] > target]) >= 3)
    for s, log_time, payload in c.data:  # every message is the bag's at its log time
        assert s == sub and bag[log_time] == payload
    c.pump(lambda: c.times[-1] > target)  # the server's time follows the playback


def test_the_arm_is_drawn_from_the_bags_states(served, client):
    server = served(paused=True)
    c = client(server.port)
    sub = _subscribed(c, server, "/arm_markers")  # not in the bag: drawn by the server
    target = sorted(_bag_states())[1234]
    c.control("pause", 1.0, target, "seek")
    c.pump(lambda: any(d[0] == sub and d[1] == target for d in c.data))
    drawn = TYPESTORE.deserialize_cdr(next(d[2] for d in c.data if d[1] == target),
                                      "visualization_msgs/msg/MarkerArray")
    state = TYPESTORE.deserialize_cdr(_bag_states()[target], "sensor_msgs/msg/JointState")
    markers = {m.ns: m for m in drawn.markers}
    assert stamp_to_ns(markers["link"].header.stamp) == target
    q, half = state.position[0], TABLE_2.l / 2
    link = markers["link"].pose.position
    assert (link.x, link.z) == pytest.approx((half * math.cos(q), half * math.sin(q)))
    assert {"pulley", "bicep", "tricep", "cable", "reference"} <= set(markers)


def test_the_end_is_reported_and_play_starts_again(served, client):
    server = served(paused=True, max_rate=0)
    c = client(server.port)
    sub = _subscribed(c, server, STATES)
    end = BagReader(SAMPLE).end_time
    c.control("play", 1.0, end - 5_000_000, "near the end")
    c.pump(lambda: any(s["status"] == "ended" for s in c.states))
    ended = next(s for s in c.states if s["status"] == "ended")
    assert ended["current_time"] == end and ended["request_id"] is None
    # With no decimation every message of the last 5 ms comes, in order, up to the last one
    # (the state may overtake the data: the server queues them apart).
    c.pump(lambda: any(d[1] == end for d in c.data))
    stamps = [d[1] for d in c.data if d[0] == sub]
    assert stamps[-6:] == list(range(end - 5_000_000, end + 1, 1_000_000))
    state = c.control("play", 1.0, None, "again")
    assert state["status"] == "playing" and state["did_seek"] is True
    assert state["current_time"] < end - 5_000_000


def test_a_bad_speed_is_refused_and_the_old_one_kept(served, client):
    server = served(paused=True)
    c = client(server.port)
    c.pump(lambda: c.ops("serverInfo"))
    state = c.control("pause", -1.0, None, "bad")
    assert state["speed"] == 1.0
    c.pump(lambda: c.ops("status", level=2))
    assert "playback speed -1" in c.ops("status", level=2)[0]["message"]


def test_a_chunk_that_cannot_be_read_is_said_and_stops_the_player(client, tmp_path):
    damaged = bytearray((SAMPLE / "sample_0.mcap").read_bytes())
    middle = len(damaged) // 2
    damaged[middle:middle + 64] = bytes(b ^ 0xFF for b in damaged[middle:middle + 64])
    (tmp_path / "damaged.mcap").write_bytes(bytes(damaged))
    server = BagServer(BagReader(tmp_path / "damaged.mcap"), port=0, paused=True)
    try:
        c = client(server.port)
        c.pump(lambda: c.ops("serverInfo"))
        c.control("play", 100.0, None, "play")
        c.pump(lambda: c.ops("status", level=2))
        assert "cannot play on" in c.ops("status", level=2)[0]["message"]
        assert "crc validation failed" in str(server.failure)
    finally:
        server.close()


def test_the_command_serves_until_interrupted(client):
    with BagReader(SAMPLE) as reader:  # the sample holds every topic of the graph it recorded
        topics = len(reader.topics)
    proc = subprocess.Popen([sys.executable, "-m", "pam_arm.cli", "replay", "--live", str(SAMPLE),
                             "--port", "0", "--start-paused"], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert "playing" not in line and f"({topics} topics, 4.999 s, paused)" in line, line
        port = int(line.split("ws://127.0.0.1:")[1].split()[0])
        c = client(port)
        c.pump(lambda: c.ops("serverInfo"))
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("live, program", [(["--live"], "pam-arm replay"),
                                           ([], "pam-arm-replay")])
def test_a_missing_bag_is_one_line(live, program):
    # Without --live, pam-arm replay is pam-arm-replay: the bag onto the graph.
    out = subprocess.run([sys.executable, "-m", "pam_arm.cli", "replay", *live, "no/such/bag"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == ["error: no/such/bag: no such bag (file or folder)"]


def test_the_time_is_sent_once_every_50_ms_of_wall_time(served, client):
    # While playing, bag time is speed × wall time, so times sent at least 50 ms of wall time
    # apart are at least 50 ms × speed of bag time apart: checked on the times themselves.
    speed = 4.0
    server = served(paused=True)
    c = client(server.port)
    c.pump(lambda: c.ops("serverInfo"))
    start, end = server.playhead.start, server.playhead.end
    c.control("play", speed, start, "from the start")
    c.pump(lambda: any(s["status"] == "ended" for s in c.states))
    c.pump(lambda: end in c.times)
    # From the seek's frame on (a seek is sent at once), up to the end (sent when reached).
    since = len(c.times) - 1 - c.times[::-1].index(start)
    played = [t for t in c.times[since:] if t < end]
    gaps = [b - a for a, b in zip(played, played[1:])]
    assert len(played) > 1 and min(gaps) >= TIME_PERIOD_NS * speed, played
    assert len(played) <= (end - start) / (TIME_PERIOD_NS * speed) + 2
