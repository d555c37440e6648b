"""Files the reader refuses, each with one line saying what is wrong, and ``bag info``."""

from __future__ import annotations

import pytest

from pam_arm_bag import (
    BagError,
    BagNotFoundError,
    BagReader,
    EmptyBagError,
    NotMcapError,
    TruncatedBagError,
    WrongProfileError,
    info,
    reindex,
)

# --- bad files ------------------------------------------------------------------------------


def _one_line(exc: Exception) -> str:
    text = str(exc)
    assert "\n" not in text and text
    return text


def test_missing_bag(tmp_path):
    with pytest.raises(BagNotFoundError) as e:
        BagReader(tmp_path / "nope")
    assert "no such bag" in _one_line(e.value)


def test_empty_file_and_empty_folder(tmp_path):
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(EmptyBagError) as e:
        BagReader(tmp_path / "empty.mcap")
    assert "empty" in _one_line(e.value)
    (tmp_path / "folder").mkdir()
    with pytest.raises(EmptyBagError) as e:
        BagReader(tmp_path / "folder")
    assert "no .mcap" in _one_line(e.value)


def test_not_mcap(tmp_path):
    path = tmp_path / "notes.mcap"
    path.write_text("these are not the bytes you are looking for\n" * 10)
    before = path.read_bytes()
    with pytest.raises(NotMcapError) as e:
        BagReader(path)
    assert "not an MCAP file" in _one_line(e.value)
    with pytest.raises(BagError):
        reindex(path)
    assert path.read_bytes() == before  # nothing written over


def test_wrong_profile(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="x-custom", library="test")
        sid = w.register_schema("S", "jsonschema", b"{}")
        cid = w.register_channel("/t", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    with pytest.raises(WrongProfileError) as e:
        BagReader(path)
    assert "'x-custom'" in _one_line(e.value)


def test_truncated_file_says_to_reindex_and_is_left_alone(tmp_path, samples):
    samples.write_run(tmp_path / "run", 1500).close()
    path = tmp_path / "run/run_0.mcap"
    cut = path.read_bytes()[: path.stat().st_size // 2]
    path.write_bytes(cut)
    with pytest.raises(TruncatedBagError) as e:
        BagReader(tmp_path / "run")
    assert "reindex" in _one_line(e.value)
    assert path.read_bytes() == cut




def test_info_lists_topics_counts_and_parameters(tmp_path, samples):
    samples.write_run(tmp_path / "run", 50).close()
    text = info(tmp_path / "run")
    assert "Messages:          100" in text
    assert "Topic: /delta_p      | Type: std_msgs/msg/Float64 | Count: 50 |" in text
    assert "/pam_arm_controller (1 snapshot): " in text and 'law="sta"' in text
