"""Every bag the graph writes, as ``pam-arm demo`` writes them (a lockstep run of each law on
each reference, recorded by the recorder in the same process), and the committed sample bag,
read through three readers that share no code with ours: rosbags' AnyReader with the bag's
own message definitions, rosbags' Jazzy typestore, and mcap-ros2-support's decoder. Every
topic, every message, zero errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from pam_arm import graph
from pam_arm_analysis.loop.simulate import Scenario
from pam_arm_common.names import PAPER_LAWS, PROFILES
from pam_arm_common.ros.process import run

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample"
JAZZY = get_typestore(Stores.ROS2_JAZZY)
LOOP_TOPICS = {"/clock", "/joint_states", "/reference", "/delta_p", "/controller_state"}


def read_with_any_reader(bag: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:  # its typestore is built from the bag's own definitions
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


def read_with_jazzy_typestore(bag: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    with AnyReader([bag], default_typestore=JAZZY) as reader:
        for connection, _, raw in reader.messages():
            JAZZY.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


def read_with_mcap_ros2(bag: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for path in sorted(bag.glob("*.mcap")):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, _, _ in reader.iter_decoded_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def check(bag: Path) -> dict[str, int]:
    """Message counts per topic, the same from all three readers."""
    counts = read_with_any_reader(bag)
    assert read_with_jazzy_typestore(bag) == counts
    assert read_with_mcap_ros2(bag) == counts
    return counts


@pytest.fixture(scope="module")
def demo_bags(tmp_path_factory) -> dict[str, Path]:
    out = {}
    for profile in PROFILES:
        for law in PAPER_LAWS:
            scenario = Scenario.paper(law, profile).with_parameters(plant={"duration": 0.3})
            bag = tmp_path_factory.mktemp("demo") / scenario.name
            assert run(lambda context: graph.build(context, scenario.parameters(), record=bag)) == 0
            out[scenario.name] = bag
    return out


@pytest.mark.parametrize("name", [f"{law}_{p}" for p in PROFILES for law in PAPER_LAWS])
def test_three_readers_read_every_message_of_a_demo_bag(demo_bags, name):
    counts = check(demo_bags[name])
    assert LOOP_TOPICS <= set(counts)
    assert all(counts[t] == 300 for t in LOOP_TOPICS), counts


def test_three_readers_read_the_committed_sample_bag():
    counts = check(SAMPLE)
    assert LOOP_TOPICS <= set(counts) and min(counts[t] for t in LOOP_TOPICS) > 0
