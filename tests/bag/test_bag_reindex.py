"""Recovery after a crash: every complete chunk back, the damaged original kept."""

from __future__ import annotations

import struct
from pathlib import Path

import yaml
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2 import Reader as RosbagsReader

from pam_arm_bag import BagReader, reindex

# --- recovery -------------------------------------------------------------------------------


def crashed_bag(samples, folder: Path) -> tuple[int, bytes]:
    """A bag as a killed recorder leaves it: 1200 messages in complete chunks, more in the
    chunk it was filling (lost), and half a record at the end. Returns (1200, file bytes)."""
    w = samples.write_run(folder, 600, chunk_seconds=0.25)
    w.flush()
    for k in range(600, 700):  # in the open chunk: lost with the process
        w.write("/delta_p", samples.cdr_float64(0.5 * k), k * 10**6, k * 10**6, k + 1)
    path = folder / f"{folder.name}_0.mcap"
    left = path.read_bytes()  # what the OS has of the file when the process dies now
    w.close()
    for p in folder.iterdir():
        p.unlink()
    path.write_bytes(left + b"\x06" + struct.pack("<Q", 5000) + b"\x00" * 100)  # a chunk cut off
    return 1200, path.read_bytes()


def test_reindex_recovers_every_complete_chunk_and_keeps_the_original(tmp_path, samples):
    folder = tmp_path / "killed"
    expected, original = crashed_bag(samples, folder)
    assert not (folder / "metadata.yaml").exists()
    assert samples.messages_in_complete_chunks(folder / "killed_0.mcap") == expected
    result = reindex(folder)
    assert result.messages == expected
    assert (folder / "killed_0.mcap.damaged").read_bytes() == original
    with BagReader(folder) as r:
        assert r.complete and r.message_count == expected
        values = [struct.unpack("<d", m.data[4:])[0] for m in r.messages(["/delta_p"])]
        assert values == [0.5 * k for k in range(600)]
        assert r.parameters()["/pam_arm_controller"]["law"] == "sta"
        assert r.topics["/delta_p"].offered_qos_profiles == (samples.OFFERED,)
    with RosbagsReader(folder) as rr:
        assert sum(1 for _ in rr.messages()) == expected
    meta = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == expected and meta["version"] == 9


def test_reindex_of_a_complete_bag_rewrites_the_same_metadata(tmp_path, samples):
    folder = tmp_path / "fine"
    samples.write_run(folder, 300).close()
    mcap_bytes = (folder / "fine_0.mcap").read_bytes()
    written = (folder / "metadata.yaml").read_text()
    result = reindex(folder)
    assert result.rebuilt == []
    assert (folder / "fine_0.mcap").read_bytes() == mcap_bytes
    assert (folder / "metadata.yaml").read_text() == written
    assert (folder / "metadata.yaml.orig").read_text() == written


def test_a_chunk_with_a_bad_crc_is_passed_over_and_named(tmp_path, samples):
    folder = tmp_path / "bitrot"
    crashed_bag(samples, folder)
    path = folder / "bitrot_0.mcap"
    with BagReader(folder, allow_truncated=True) as reader:
        before = reader.message_count  # what the crash left complete
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        offsets = []
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                offsets.append(record)
            if len(offsets) == 2:
                break
    # flip a byte inside the second chunk's compressed data
    second = data.find(offsets[1].data)
    data[second + len(offsets[1].data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    bad = sum(isinstance(r, Message) for r in breakup_chunk(offsets[1], validate_crc=False))
    result = reindex(folder)
    assert result.messages == before - bad
    assert [(d.start, d.end) for d in result.lost] == [
        (offsets[1].message_start_time, offsets[1].message_end_time)]
