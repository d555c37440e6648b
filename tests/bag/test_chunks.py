"""The chunk reader slices the same messages out of a file as the mcap library reads, and
refuses a chunk whose bytes were damaged, naming it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader

from pam_arm_bag import BagReader, BagWriter, CorruptBagError
from pam_arm_bag.chunks import file_messages

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample"


def _library(path: Path) -> list[tuple]:
    with open(path, "rb") as f:
        return [(c.id, m.sequence, m.log_time, m.publish_time, bytes(m.data))
                for _, c, m in make_reader(f).iter_messages(log_time_order=False)]


def _fast(path: Path, channels=None) -> list[tuple]:
    return [(c, s, lt, pt, bytes(d)) for c, s, lt, pt, d in file_messages(path, channels)]


def test_the_sample_bag_reads_as_the_library_reads_it():
    mcap = next(SAMPLE.glob("*.mcap"))
    assert _fast(mcap) == _library(mcap)


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_a_written_bag_with_a_channel_filter(tmp_path, compression):
    bag = tmp_path / "bag"
    with BagWriter(bag, compression=compression, chunk_size=4096) as writer:
        writer.add_topic("/a", "std_msgs/msg/Float64")
        writer.add_topic("/b", "std_msgs/msg/Float64")
        for k in range(3000):
            writer.write("/a" if k % 3 else "/b", bytes(12) + k.to_bytes(4, "little"), k)
    mcap = next(bag.glob("*.mcap"))
    everything = _library(mcap)
    assert _fast(mcap) == everything
    b_channel = everything[0][0]  # k = 0 went to /b
    assert _fast(mcap, {b_channel}) == [m for m in everything if m[0] == b_channel]
    with BagReader(bag) as reader:  # what BagReader gives in file order
        assert [bytes(m.data) for m in reader.messages(order="file")] == [m[4] for m in everything]


def test_a_damaged_chunk_is_named(tmp_path):
    bag = tmp_path / "damaged"
    shutil.copytree(SAMPLE, bag)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 3] = bytes(b ^ 0xFF for b in data[middle:middle + 3])
    mcap.write_bytes(bytes(data))
    with pytest.raises(CorruptBagError, match=r"the chunk at byte \d+ .*damaged"):
        _fast(mcap)
