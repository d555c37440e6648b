"""The recorder and the replay on a live graph: every message into the bag, parameters too;
SIGINT/SIGTERM close a valid bag, SIGKILL + reindex recovers every complete chunk; the replay
publishes what the bag holds, and replayed into a live lockstep controller gives the recorded
ΔP exactly."""

from __future__ import annotations

import signal
import struct
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from pam_arm_bag import (
    BagError,
    BagExistsError,
    BagReader,
    BagWriter,
    Qos,
    TruncatedBagError,
    reindex,
)
from pam_arm_bag.recorder import RecorderConfig, RecorderNode
from pam_arm_bag.replay import ReplayNode
from pam_arm_common.msgdefs import type_hash
from pam_arm_common.ros.process import StartupError
from pam_arm_common.schema import specs

#: Test publishers keep every message until it is acknowledged (a test publishes faster than
#: the graph's 1 kHz), so that a loss can only be the recorder's.
DEEP = QoSProfile(depth=5000)


class Source(Node):
    """Once the recorder is matched, publishes ``n`` ticks, one of each per timer callback:
    /clock = k ms, delta_p = k / 2, joint_states with q = k / 1000, /extra = "m<k>"."""

    def __init__(self, context, n: int, topics=("clock", "delta_p", "joint_states", "extra")):
        super().__init__("source", context=context)
        self.declare_parameter("gain", 2.5)
        self.n, self.k = n, 0
        made = {"clock": (Clock, "/clock"), "delta_p": (Float64, "delta_p"),
                "joint_states": (JointState, "joint_states"), "extra": (String, "/extra")}
        self.pubs = {name: self.create_publisher(made[name][0], made[name][1], DEEP)
                     for name in topics}
        # /clock also has the recorder's time source among its subscribers
        self.needed = {name: 2 if name == "clock" else 1 for name in topics}
        self.create_timer(0.001, self._tick)

    def matched(self) -> bool:
        return all(p.get_subscription_count() >= self.needed[name]
                   for name, p in self.pubs.items())

    def _tick(self) -> None:
        if self.k >= self.n or not self.matched():
            return
        k = self.k
        if "clock" in self.pubs:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(k * 1_000_000, 1_000_000_000)
            self.pubs["clock"].publish(msg)
        if "delta_p" in self.pubs:
            self.pubs["delta_p"].publish(Float64(data=0.5 * k))
        if "joint_states" in self.pubs:
            self.pubs["joint_states"].publish(JointState(name=["elbow"], position=[k / 1000.0]))
        if "extra" in self.pubs:
            self.pubs["extra"].publish(String(data=f"m{k}"))
        self.k += 1


def snapshots_in(out: Path) -> list:
    """The parameter snapshots in a bag being written: the recorder hands each to the OS at
    once, outside the chunk it is filling."""
    with BagReader(out, allow_truncated=True) as r:
        return r.parameter_snapshots()


def values(reader: BagReader, topic: str, cls, get) -> list:
    return [get(deserialize_message(m.data, cls)) for m in reader.messages([topic])]


def test_records_every_message_of_the_graph_with_parameters(
        context, executor, spin_until, tmp_path):
    out = tmp_path / "run"
    rec = RecorderNode(context=context, parameter_overrides=[Parameter("output", value=str(out))])
    src = Source(context, 500)
    executor.add_node(rec)
    executor.add_node(src)
    topics = ("/clock", "/delta_p", "/joint_states", "/extra")
    assert spin_until(executor, lambda: all(rec.counts.get(t, 0) >= 500 for t in topics))
    assert spin_until(executor, lambda: any(s.node == "/source" for s in snapshots_in(out)))
    src.set_parameters([Parameter("gain", value=3.0)])
    assert spin_until(executor, lambda: any(
        s.node == "/source" and s.reason == "parameter_event" for s in snapshots_in(out)))
    rec.close()

    with BagReader(out) as r:
        assert {t: r.topics[t].message_count for t in topics} == {t: 500 for t in topics}
        assert values(r, "/delta_p", Float64, lambda m: m.data) == [0.5 * k for k in range(500)]
        assert values(r, "/joint_states", JointState, lambda m: m.position[0]) == [
            k / 1000.0 for k in range(500)]
        assert values(r, "/extra", String, lambda m: m.data) == [f"m{k}" for k in range(500)]
        stamps = values(r, "/clock", Clock, lambda m: m.clock.sec * 10**9 + m.clock.nanosec)
        assert stamps == [k * 10**6 for k in range(500)]
        # sim time by default: log times on the /clock axis, publish times from the wall clock
        delta_p = list(r.messages(["/delta_p"]))
        assert all(0 <= m.log_time <= 499 * 10**6 for m in delta_p)
        assert all(m.publish_time > 10**18 for m in delta_p)
        info = r.topics["/delta_p"]
        assert info.type_description_hash == type_hash("std_msgs/msg/Float64")
        assert [(q.reliability, q.durability) for q in info.offered_qos_profiles] == [
            ("reliable", "volatile")]
        params = r.parameters()
        assert params["/source"]["gain"] == 3.0
        assert params["/pam_arm_recorder"]["output"] == str(out)
        assert params["/pam_arm_recorder"]["use_sim_time"] is True
    with RosbagsReader(out) as rr:
        counts = {c.topic: c.msgcount for c in rr.connections}
        assert {t: counts[t] for t in topics} == {t: 500 for t in topics}
        assert sum(1 for c, _, _ in rr.messages() if c.topic == "/extra") == 500


def test_given_topics_only_and_wall_time(context, executor, spin_until, tmp_path):
    out = tmp_path / "some"
    rec = RecorderNode(context=context, parameter_overrides=[
        Parameter("output", value=str(out)), Parameter("topics", value=["delta_p"]),
        Parameter("use_sim_time", value=False)])
    src = Source(context, 200, topics=("delta_p", "extra"))
    src.needed["extra"] = 0  # not recorded: nothing will subscribe
    executor.add_node(rec)
    executor.add_node(src)
    assert spin_until(executor, lambda: rec.counts.get("/delta_p", 0) >= 200 and src.k >= 200)
    rec.close()
    with BagReader(out) as r:
        assert set(r.topics) <= {"/delta_p", "/clock", "/parameter_events"}
        assert r.topics["/delta_p"].message_count == 200
        msgs = list(r.messages(["/delta_p"]))
        # wall time: the middleware's receive time, never before the source time
        assert all(m.log_time > 10**18 and m.log_time >= m.publish_time for m in msgs)


def test_hidden_topics_are_left_out_as_ros2_bag_record_a_does(context, tmp_path):
    rec = RecorderNode(context=context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "all"))])
    try:
        assert [t for t in ("/extra", "/arm2/joint_states", "/_hidden", "/arm2/_private/x",
                            "/arm2/x_y") if rec._wanted(t)] == ["/extra", "/arm2/joint_states",
                                                                 "/arm2/x_y"]
    finally:
        rec.destroy_node()


def test_its_parameters_come_from_the_schema_a_bad_one_refused_in_one_line(
        context, tmp_path):
    assert [(s.name, s.kind, s.default, s.read_only) for s in specs(RecorderConfig)] == [
        ("output", "string", "", True), ("topics", "string[]", (), True),
        ("depth", "integer", 1000, True)]
    refused = r"^pam_arm_recorder: parameter depth = 0: must be >= 1$"
    with pytest.raises(StartupError, match=refused):
        RecorderNode(context=context, parameter_overrides=[
            Parameter("output", value=str(tmp_path / "never")), Parameter("depth", value=0)])
    assert not (tmp_path / "never").exists()
    rec = RecorderNode(context=context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "deep")), Parameter("depth", value=5)])
    try:
        assert rec.depth == 5 and rec.describe_parameter("depth").read_only
    finally:
        rec.destroy_node()


def test_refuses_to_write_over_an_existing_bag(context, tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    (out / "metadata.yaml").write_text("precious")
    with pytest.raises(BagExistsError):
        RecorderNode(context=context, parameter_overrides=[Parameter("output", value=str(out))])
    assert (out / "metadata.yaml").read_text() == "precious"
    assert [p.name for p in out.iterdir()] == ["metadata.yaml"]
    # and the refused recorder is gone at once, not left in the graph
    other = Node("other", context=context)
    assert "pam_arm_recorder" not in other.get_node_names()
    other.destroy_node()


# --- the recorder as a process --------------------------------------------------------------


def start_recorder(processes, out: Path) -> subprocess.Popen:
    return processes.start(
        [sys.executable, "-m", "pam_arm_bag.recorder", "--ros-args", "-p", f"output:={out}",
         "-p", "use_sim_time:=false", "-p", "topics:=[delta_p]"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def on_disk(out: Path) -> int:
    """Messages of /delta_p in the complete chunks of a bag being written."""
    try:
        with BagReader(out, allow_truncated=True) as r:
            info = r.topics.get("/delta_p")
            return info.message_count if info else 0
    except BagError:
        return 0


def recorded_values(out: Path) -> list[float]:
    with BagReader(out) as r:
        return [struct.unpack("<d", m.data[4:])[0] for m in r.messages(["/delta_p"])]


@contextmanager
def recording_300(context, executor, spin_until, processes, out: Path):
    """A recorder process on ``out`` with 300 ΔP messages on disk: (process, source); the
    ``processes`` fixture stops it if the test left it running."""
    proc = start_recorder(processes, out)
    src = Source(context, 300, topics=("delta_p",))
    executor.add_node(src)
    assert spin_until(executor, lambda: src.k >= 300 and on_disk(out) >= 300)
    yield proc, src


@pytest.mark.subprocess
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_closes_a_valid_bag(
        context, executor, spin_until, tmp_path, sig, processes):
    out = tmp_path / "bag"
    with recording_300(context, executor, spin_until, processes, out) as (proc, _):
        proc.send_signal(sig)
        output, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, output
    assert (out / "metadata.yaml").exists()
    assert recorded_values(out) == [0.5 * k for k in range(300)]
    with RosbagsReader(out) as rr:
        assert sum(1 for _ in rr.messages()) == sum(c.msgcount for c in rr.connections) >= 300


@pytest.mark.subprocess
def test_sigkill_then_reindex_recovers_every_complete_chunk(
        context, executor, spin_until, tmp_path, samples, processes):
    out = tmp_path / "killed"
    with recording_300(context, executor, spin_until, processes, out) as (proc, src):
        src.n = 400  # 100 more, acknowledged by the recorder but not yet in a closed chunk
        assert spin_until(executor, lambda: src.k >= 400)
        assert src.pubs["delta_p"].wait_for_all_acked(Duration(seconds=10))
        proc.kill()
        proc.wait(timeout=10)
    assert not (out / "metadata.yaml").exists()
    mcap_file = out / "killed_0.mcap"
    original = mcap_file.read_bytes()
    complete = samples.messages_in_complete_chunks(mcap_file)
    assert 300 <= complete <= 400
    with pytest.raises(TruncatedBagError):
        BagReader(out)
    result = reindex(out)
    assert result.messages == complete
    assert (out / "killed_0.mcap.damaged").read_bytes() == original
    assert recorded_values(out) == [0.5 * k for k in range(complete)]
    with RosbagsReader(out) as rr:
        assert sum(1 for _ in rr.messages()) == complete


# --- replay ---------------------------------------------------------------------------------


def small_bag(folder: Path, n: int = 200) -> list[tuple[str, bytes]]:
    """A bag of n Float64 on /delta_p and n Strings on /names, 1 ms apart."""
    from rclpy.serialization import serialize_message

    w = BagWriter(folder)
    w.add_topic("/delta_p", "std_msgs/msg/Float64", [Qos(history="unknown", depth=0)])
    w.add_topic("/names", "std_msgs/msg/String", [Qos(history="unknown", depth=0)])
    out = []
    for k in range(n):
        for topic, msg in (("/delta_p", Float64(data=k * 0.25)), ("/names", String(data=f"n{k}"))):
            data = serialize_message(msg)
            w.write(topic, data, k * 1_000_000)
            out.append((topic, data))
    w.close()
    return out


class Sink(Node):
    def __init__(self, context, topics: dict[str, type]):
        super().__init__("sink", context=context)
        self.got: dict[str, list[bytes]] = {t: [] for t in topics}
        for topic, cls in topics.items():
            self.create_subscription(cls, topic, self.got[topic].append, DEEP, raw=True)


def run_replay(processes, args: list[str]) -> subprocess.Popen:
    return processes.start([sys.executable, "-m", "pam_arm_bag.replay", *args],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.subprocess
def test_replay_publishes_what_the_bag_holds_with_remapping(
        context, executor, spin_until, tmp_path, processes):
    written = small_bag(tmp_path / "b")
    sink = Sink(context, {"/delta_p": Float64, "/moved": String})
    executor.add_node(sink)
    proc = run_replay(processes, [str(tmp_path / "b"), "--rate", "4", "--wait-for-subscribers",
                                  "30", "--ros-args", "-r", "/names:=/moved"])
    assert spin_until(executor, lambda: sum(map(len, sink.got.values())) >= 400
                      or proc.poll() is not None)
    assert spin_until(executor, lambda: sum(map(len, sink.got.values())) >= 400, 10)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert sink.got["/delta_p"] == [d for t, d in written if t == "/delta_p"]
    # The middleware pads a payload to 4 bytes on the wire: compare the decoded strings.
    assert [deserialize_message(d, String).data for d in sink.got["/moved"]] == [
        f"n{k}" for k in range(200)]


def test_replay_topic_filter_and_unknown_topic(context, tmp_path):
    small_bag(tmp_path / "b", 5)
    with BagReader(tmp_path / "b") as reader:
        node = ReplayNode(reader, topics=["delta_p"], context=context)
        replayed = [t for t in ("/delta_p", "/names")
                    if any(i.node_name == node.get_name()
                           for i in node.get_publishers_info_by_topic(t))]
        assert replayed == ["/delta_p"]
        node.destroy_node()
        with pytest.raises(ValueError, match="not in the bag: /nope"):
            ReplayNode(reader, topics=["/nope"], context=context)


@pytest.mark.subprocess
def test_replay_of_a_bad_file_is_one_line_and_a_failure(
        tmp_path, processes):
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "text.mcap").write_text("hello\n" * 20)
    small_bag(tmp_path / "cut", 50)
    cut = tmp_path / "cut/cut_0.mcap"
    cut.write_bytes(cut.read_bytes()[:-200])
    cases = {"missing": tmp_path / "nope", "empty": tmp_path / "empty.mcap",
             "not MCAP": tmp_path / "text.mcap", "truncated": tmp_path / "cut"}
    procs = {name: run_replay(processes, [str(path)]) for name, path in cases.items()}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (name, err)


@pytest.mark.subprocess
def test_replay_into_a_live_lockstep_controller_gives_the_recorded_delta_p(
        context, executor, spin_until, tmp_path, processes):
    from pam_arm import graph
    from pam_arm_analysis.loop.simulate import Scenario
    from pam_arm_control.node import ControllerNode

    scenario = Scenario.paper("sta", "steps").with_parameters(plant={"duration": 0.3})
    nodes = graph.build(context, scenario.parameters(), record=tmp_path / "run")
    for node in nodes:
        executor.add_node(node)
    plant, recorder = nodes[-1], nodes[0]
    assert spin_until(executor, lambda: plant.finished.done()
                      and recorder.counts.get("/delta_p", 0) >= 300)
    for node in nodes:
        executor.remove_node(node)
        if hasattr(node, "close"):
            node.close()
        node.destroy_node()
    with BagReader(tmp_path / "run") as r:
        recorded = [struct.unpack("<d", m.data[4:])[0] for m in r.messages(["/delta_p"])]
    assert len(recorded) == 300

    controller = ControllerNode(context=context, parameter_overrides=[
        Parameter(k, value=list(v) if isinstance(v, tuple) else v)
        for k, v in scenario.parameters()["pam_arm_controller"].items()])
    answers: list[float] = []
    probe = Node("probe", context=context)
    sub = probe.create_subscription(Float64, "delta_p", lambda m: answers.append(m.data), DEEP)
    executor.add_node(controller)
    executor.add_node(probe)
    assert spin_until(executor, lambda: sub.get_publisher_count() >= 1)
    # The replay is no plant: it does not listen to delta_p, so the lockstep controller holds
    # the states it sends, in order, and answers them all once it has given up waiting for a
    # plant (1 s). Half speed: a loaded machine must not overflow the 0.1 s input queues.
    proc = run_replay(processes, [str(tmp_path / "run"), "--topics", "joint_states", "reference",
                                  "/clock", "--wait-for-subscribers", "--rate", "0.5"])
    assert spin_until(executor, lambda: len(answers) >= 300), f"{len(answers)} answers"
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert answers == recorded

