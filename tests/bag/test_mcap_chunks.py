"""The chunk reader slices the same messages out of a file as the mcap library reads, and
refuses a chunk whose bytes were damaged, naming it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message

from pam_arm_bag import BagReader, BagWriter, CorruptBagError
from pam_arm_bag.mcap_files import complete_records, file_messages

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


def _damage(mcap: Path) -> None:
    """Flip three bytes in the middle of the file: inside a chunk's compressed bytes."""
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 3] = bytes(b ^ 0xFF for b in data[middle:middle + 3])
    mcap.write_bytes(bytes(data))


def test_a_damaged_chunk_is_named(tmp_path):
    bag = tmp_path / "damaged"
    shutil.copytree(SAMPLE, bag)
    mcap = next(bag.glob("*.mcap"))
    _damage(mcap)
    with pytest.raises(CorruptBagError, match=r"the chunk at byte \d+ .*damaged"):
        _fast(mcap)


def test_reindex_recovers_the_chunks_around_a_damaged_one_and_says_what_is_lost(tmp_path):
    from pam_arm_analysis.loop.runs import read_run
    from pam_arm_analysis.report import measure
    from pam_arm_bag import info, reindex

    bag = tmp_path / "damaged"
    shutil.copytree(SAMPLE, bag)
    _damage(next(bag.glob("*.mcap")))
    with BagReader(bag) as reader:
        (path, chunk), = reader.damaged_chunks()
        before = reader.message_count
    assert "fails its check" in info(bag)
    result = reindex(bag)
    assert result.lost == (chunk,) and "lost a damaged chunk" in str(result)
    assert (bag / f"{path.name}.damaged").exists()  # the original is kept
    with BagReader(bag) as reader:
        assert reader.damaged_chunks() == []
        assert reader.lost_spans() == [(chunk.start, chunk.end)]
        lost_messages = before - reader.message_count
    assert 0 < lost_messages < before
    assert "a damaged chunk that reindex passed over" in info(bag)
    run = read_run(bag)
    assert run.lost == ((chunk.start / 1e9, chunk.end / 1e9),)
    assert any("damaged chunk" in note for note in measure("recovered", run).notes)
    # every message but the lost chunk's is the original's, in the original's order
    pristine = next(SAMPLE.glob("*.mcap"))
    lost = next([(m.log_time, bytes(m.data)) for m in inner if isinstance(m, Message)]
                for record, inner, _ in complete_records(pristine)
                if isinstance(record, Chunk) and record.message_start_time == chunk.start
                and record.message_end_time == chunk.end)
    assert len(lost) == lost_messages
    with BagReader(SAMPLE) as original:
        expected = [(m.log_time, bytes(m.data)) for m in original.messages(order="file")]
    with BagReader(bag) as reader:
        recovered = [(m.log_time, bytes(m.data)) for m in reader.messages(order="file")]
    assert recovered == [m for m in expected if m not in set(lost)]
