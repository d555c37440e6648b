"""What the writer puts in a bag, without ROS: schemas and hashes as rosbag2 writes them,
metadata.yaml, chunks; read back by our reader, by ``mcap``'s own and by ``rosbags``."""

from __future__ import annotations

import struct

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2 import Reader as RosbagsReader

from pam_arm_bag import BagExistsError, BagReader, BagWriter
from pam_arm_common.msgdefs import message_definition, share_directories, type_hash

# --- definitions and hashes ---------------------------------------------------------------


def test_definition_is_the_msg_text_then_each_dependency_as_rosbag2_writes_it(samples):
    enc, text = message_definition(samples.JOINT_STATE)
    share = next(s for s in share_directories() if (s / "sensor_msgs").is_dir())
    own = (share / "sensor_msgs/msg/JointState.msg").read_text()
    header = (share / "std_msgs/msg/Header.msg").read_text()
    time_ = (share / "builtin_interfaces/msg/Time.msg").read_text()
    line = "=" * 80 + "\n"
    assert enc == "ros2msg"
    assert text == (own + "\n" + line + "MSG: std_msgs/Header\n" + header
                    + "\n" + line + "MSG: builtin_interfaces/Time\n" + time_)


def test_dependencies_come_sorted_depth_first_once_each():
    # The order of ParameterEvent's schema in a bag recorded by rosbag2 itself.
    _, text = message_definition("rcl_interfaces/msg/ParameterEvent")
    heads = [ln[5:] for ln in text.splitlines() if ln.startswith("MSG: ")]
    assert heads == ["builtin_interfaces/Time", "rcl_interfaces/Parameter",
                     "rcl_interfaces/ParameterValue"]


def test_unknown_type_gives_an_empty_unknown_definition_like_rosbag2():
    assert message_definition("no_such_pkg/msg/Nothing") == ("unknown", "")
    assert type_hash("no_such_pkg/msg/Nothing") == ""


def test_type_hash_is_the_installed_type_description_hash(samples):
    # The hash Fast DDS discovery reports for std_msgs/Float64 on Jazzy.
    assert type_hash(samples.FLOAT64) == (
        "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a")


# --- round trips --------------------------------------------------------------------------


def test_round_trip_through_our_reader(tmp_path, samples):
    samples.write_run(tmp_path / "run", 2500).close()
    with BagReader(tmp_path / "run") as r:
        assert r.message_count == 5000
        assert r.topics["/delta_p"].message_count == 2500
        assert r.topics["/never"].message_count == 0
        assert r.topics["/never"].offered_qos_profiles == (samples.OFFERED, samples.OFFERED)
        assert r.topics["/delta_p"].type_description_hash == type_hash(samples.FLOAT64)
        assert r.topics["/joint_states"].definition == message_definition(samples.JOINT_STATE)[1]
        msgs = list(r.messages(["/delta_p"]))
        assert [struct.unpack("<d", m.data[4:])[0] for m in msgs] == [0.5 * k for k in range(2500)]
        assert [m.log_time for m in msgs] == [k * 10**6 for k in range(2500)]
        assert [m.publish_time for m in msgs] == [10**18 + k * 10**6 for k in range(2500)]
        assert [m.sequence for m in msgs] == list(range(1, 2501))
        assert r.start_time == 0 and r.end_time == 2499 * 10**6
        params = r.parameters()
        assert params["/pam_arm_sim"] == {"dt": 0.001, "mode": "lockstep"}
        assert params["/pam_arm_controller"]["frequencies"] == [0.02, 0.05]
        assert [s.reason for s in r.parameter_snapshots()] == ["start", "change"]


def test_metadata_yaml_is_rosbag2_version_9(tmp_path, samples):
    samples.write_run(tmp_path / "run", 100).close()
    text = (tmp_path / "run/metadata.yaml").read_text()
    meta = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 200
    assert meta["duration"] == {"nanoseconds": 99 * 10**6}
    assert meta["starting_time"] == {"nanoseconds_since_epoch": 0}
    assert meta["relative_file_paths"] == ["run_0.mcap"]
    assert meta["files"] == [{"path": "run_0.mcap",
                              "starting_time": {"nanoseconds_since_epoch": 0},
                              "duration": {"nanoseconds": 99 * 10**6}, "message_count": 200}]
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    assert meta["custom_data"] is None and meta["ros_distro"] == "jazzy"
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert {n: t["message_count"] for n, t in topics.items()} == {
        "/delta_p": 100, "/joint_states": 100, "/never": 0}
    md = topics["/delta_p"]["topic_metadata"]
    assert md["type"] == samples.FLOAT64 and md["serialization_format"] == "cdr"
    assert md["type_description_hash"] == type_hash(samples.FLOAT64)
    # version 9: the QoS is a YAML list, policy names as words, durations as sec/nsec
    assert md["offered_qos_profiles"] == [{
        "history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
        "deadline": {"sec": 9223372036, "nsec": 854775807},
        "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": "automatic",
        "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
        "avoid_ros_namespace_conventions": False}]
    # laid out as yaml-cpp writes it (what ros2 bag info and rosbags expect to find)
    assert text.startswith(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n")
    assert ("\n        offered_qos_profiles:\n          - history: unknown\n"
            "            depth: 0\n") in text
    assert "\n  custom_data: ~\n  ros_distro: jazzy" in text and not text.endswith("\n")


def test_mcap_library_reads_a_rosbag2_file(tmp_path, samples):
    samples.write_run(tmp_path / "run", 2500).close()
    path = tmp_path / "run/run_0.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            samples.FLOAT64: "ros2msg", samples.JOINT_STATE: "ros2msg"}
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == {"/delta_p", "/joint_states", "/never"}
        assert all(c.message_encoding == "cdr" for c in channels.values())
        assert set(channels["/delta_p"].metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert yaml.safe_load(channels["/delta_p"].metadata["offered_qos_profiles"])[0][
            "history"] == "unknown"
        assert summary.statistics.message_count == 5000
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        values = [struct.unpack("<d", m.data[4:])[0]
                  for _, c, m in reader.iter_messages(topics=["/delta_p"])]
        assert values == [0.5 * k for k in range(2500)]
        records = [m.name for m in reader.iter_metadata()]
        assert records == ["rosbag2", "ros_parameters", "ros_parameters", "rosbag2"]
        last = yaml.safe_load(list(reader.iter_metadata())[-1].metadata["serialized_metadata"])
        assert last["version"] == 9 and last["message_count"] == 5000


def test_rosbags_reads_every_message(tmp_path, samples):
    samples.write_run(tmp_path / "run", 2500).close()
    with RosbagsReader(tmp_path / "run") as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        assert counts == {"/delta_p": 2500, "/joint_states": 2500, "/never": 0}
        # rosbags pairs metadata.yaml's topics with the MCAP channels by QoS: a mismatch
        # would silently give no messages, so count them.
        seen = {"/delta_p": [], "/joint_states": []}
        for conn, t, raw in r.messages():
            msg = samples.TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            seen[conn.topic].append((t, msg.data if conn.topic == "/delta_p" else msg.position[0]))
    assert seen["/delta_p"] == [(k * 10**6, 0.5 * k) for k in range(2500)]
    assert seen["/joint_states"] == [(k * 10**6, 0.001 * k) for k in range(2500)]


def test_a_bag_written_by_rosbags_is_read(tmp_path, samples):
    from rosbags.rosbag2 import StoragePlugin, Writer

    folder = tmp_path / "theirs"
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/x", samples.FLOAT64, typestore=samples.TYPESTORE)
        for k in range(10):
            w.write(conn, 1000 + k, samples.cdr_float64(float(k)))
    with BagReader(folder) as r:
        assert r.topics["/x"].type == samples.FLOAT64
        assert [(m.log_time, m.data) for m in r.messages()] == [
            (1000 + k, samples.cdr_float64(float(k))) for k in range(10)]


def test_messages_come_in_log_time_order_across_chunks(tmp_path, samples):
    w = BagWriter(tmp_path / "b", chunk_size=200)
    w.add_topic("/a", samples.FLOAT64)
    times = [5, 1, 9, 3, 7, 2, 8, 4, 6, 0]
    for i, t in enumerate(times):
        w.write("/a", samples.cdr_float64(i), t)
    w.close()
    with BagReader(tmp_path / "b") as r:
        assert [m.log_time for m in r.messages()] == sorted(times)
        assert [m.log_time for m in r.messages(order="file")] == times
        assert [m.log_time for m in r.messages(start=3, stop=7)] == [3, 4, 5, 6]


def test_chunks_close_every_second_of_data(tmp_path, samples):
    samples.write_run(tmp_path / "run", 3500).close()  # 3.5 s of data
    with open(tmp_path / "run/run_0.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 4
    assert all(c.message_end_time - c.message_start_time <= 10**9 for c in chunks)


def test_chunks_close_by_size_too_and_stay_within_a_second(tmp_path, samples):
    samples.write_run(tmp_path / "run", 3500, chunk_size=16 * 1024).close()
    with open(tmp_path / "run/run_0.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 10
    # the library closes a chunk once it has passed chunk_size: by one message at most
    assert all(c.uncompressed_size <= 16 * 1024 + 200 for c in chunks)
    assert all(c.message_end_time - c.message_start_time <= 10**9 for c in chunks)


def test_a_channel_is_written_with_its_first_message_and_the_qos_known_then(tmp_path, samples):
    w = BagWriter(tmp_path / "b")
    w.add_topic("/early", samples.FLOAT64)  # subscribed before any publisher: no offers yet
    w.add_topic("/late", samples.FLOAT64)
    assert w.update_topic("/early", offered_qos_profiles=[samples.OFFERED],
                          type_description_hash="h")
    w.write("/early", samples.cdr_float64(1.0), 1)
    assert not w.update_topic("/early", offered_qos_profiles=[])  # in the file: frozen
    w.flush()
    w.write("/late", samples.cdr_float64(2.0), 2)
    w.close()
    with open(tmp_path / "b/b_0.mcap", "rb") as f:
        chunks = [breakup_chunk(r) for r in StreamReader(f, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    kinds = [[type(r).__name__ for r in chunk] for chunk in chunks]
    assert kinds == [["Schema", "Channel", "Message"], ["Channel", "Message"]]
    early = chunks[0][1]
    assert early.topic == "/early" and early.metadata["topic_type_hash"] == "h"
    assert yaml.safe_load(early.metadata["offered_qos_profiles"])[0]["history"] == "unknown"


def test_never_writes_over_an_existing_folder(tmp_path):
    folder = tmp_path / "taken"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    with pytest.raises(BagExistsError, match="already exists"):
        BagWriter(folder)
    assert [p.name for p in folder.iterdir()] == ["keep.txt"]
    assert (folder / "keep.txt").read_text() == "mine"
