"""Recovering a bag after its recorder was killed, or a chunk was damaged: :func:`reindex`.
No ROS here.

A killed recorder leaves an MCAP file with no summary, no footer and no ``metadata.yaml``;
a flipped bit on a disk leaves a chunk whose CRC fails. :func:`reindex` rebuilds a readable
bag from every complete, valid chunk, keeping the damaged file, and writes the log times the
bad chunks held into the bag (:data:`pam_arm_bag.mcap_files.LOST_RECORD`), where the reader
and ``bag info`` say them.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Message, Metadata, Schema

from pam_arm_bag.errors import BagExistsError, BagNotFoundError, EmptyBagError
from pam_arm_bag.mcap_files import (
    LOST_RECORD,
    Damaged,
    complete_records,
    damaged_chunks,
    finish_mcap,
    read_mcap,
    split_files,
    start_mcap,
)
from pam_arm_bag.metadata import bag_metadata, default_ros_distro, write_metadata_yaml
from pam_arm_bag.reader import BagReader

__all__ = ["reindex", "ReindexResult"]


@dataclass
class ReindexResult:
    """What :func:`reindex` did."""

    folder: Path
    rebuilt: list[Path]  #: MCAP files rewritten from what was recovered
    kept: list[Path]  #: the damaged originals, renamed, untouched
    messages: int  #: messages in the bag now
    chunks: int  #: complete chunks recovered from damaged files
    discarded_bytes: int  #: bytes at the end of damaged files that held nothing complete
    metadata_written: bool = True  #: False for a bare .mcap beside other files
    lost: tuple = ()  #: the damaged chunks passed over (:class:`pam_arm_bag.mcap_files.Damaged`)

    def __str__(self) -> str:
        if not self.rebuilt:
            what = "metadata.yaml rewritten" if self.metadata_written else "nothing to do"
            return f"{self.folder}: every file was complete; {what} ({self.messages} messages)"
        kept = ", ".join(p.name for p in self.kept)
        lost = "".join(f"; lost a damaged chunk of log times {d.start / 1e9:.3f}-"
                       f"{d.end / 1e9:.3f} s" for d in self.lost)
        return (f"{self.folder}: recovered {self.messages} messages from {self.chunks} complete "
                f"chunks; {self.discarded_bytes} bytes at the end held nothing complete{lost}; "
                f"damaged original kept as {kept}")


def reindex(path: str | os.PathLike) -> ReindexResult:
    """Make a bag readable again after its recorder died (SIGKILL, power loss).

    Every MCAP file of the bag folder (or the bare ``.mcap``, whose folder is used) that
    lacks its footer is rebuilt from every complete, CRC-valid record before the first damaged
    or cut-off one: schemas, channels, messages of complete chunks (one chunk each, as in the
    original), metadata records (parameters, rosbag2's). The damaged original is renamed to
    ``<name>.mcap.damaged`` beside the new file (never deleted; an earlier one is never
    overwritten: reindex refuses). ``metadata.yaml`` is then written from the files (a previous
    one is kept as ``metadata.yaml.orig``), as ``ros2 bag reindex`` does, unless a bare
    ``.mcap`` was given that shares its folder with other ``.mcap`` files. Complete files are
    not touched.

    Parameters
    ----------
    path : str or os.PathLike
        The bag folder, or one ``.mcap`` file of it.
    """
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f"{path}: no such bag (file or folder)")
    folder = path.parent if path.is_file() else path
    files = [path] if path.is_file() else split_files(folder)
    if not files:
        raise EmptyBagError(f"{folder}: no .mcap file in this folder: nothing to reindex")
    rebuilt, kept = [], []
    chunks = discarded = 0
    lost: list[Damaged] = []
    for file in files:
        found = read_mcap(file, allow_truncated=True)
        if found.complete and not damaged_chunks(file):
            continue
        damaged = file.with_name(file.name + ".damaged")
        if damaged.exists():
            raise BagExistsError(f"{damaged} already exists: an earlier reindex kept it; move "
                                 f"it away first")
        os.rename(file, damaged)
        n_chunks, used = _rebuild(damaged, file, found, lost)
        chunks += n_chunks
        if not found.complete:  # a complete file's summary is written anew, not lost
            discarded += found.size - used
        rebuilt.append(file)
        kept.append(damaged)
    with BagReader(path, metadata_yaml=False) as reader:  # it may be what is broken
        # rosbag2's reindexer keeps the recording's own settings from its metadata record
        meta = reader.rosbag2_metadata()
        distro = meta.get("ros_distro") or reader.ros_distro or default_ros_distro()
        node = bag_metadata(list(reader.topics.values()), reader.file_entries,
                            meta.get("custom_data") or {}, str(distro))
        messages = reader.message_count
    # A bare .mcap among other files is not a bag folder: no metadata.yaml for it then.
    is_bag_folder = not path.is_file() or [p.name for p in folder.glob("*.mcap")] == [path.name]
    if is_bag_folder:
        yaml_path = folder / "metadata.yaml"
        if yaml_path.exists() and not (folder / "metadata.yaml.orig").exists():
            os.replace(yaml_path, folder / "metadata.yaml.orig")
        write_metadata_yaml(folder, node)
    return ReindexResult(folder, rebuilt, kept, messages, chunks, discarded, is_bag_folder,
                         tuple(lost))


def _rebuild(damaged: Path, target: Path, found, lost: list[Damaged]) -> tuple[int, int]:
    """Write ``target`` from what is complete and valid in ``damaged`` (``found``: what its
    summary or data section declared), the chunks passed over appended to ``lost``. Returns
    (chunks recovered, bytes of ``damaged`` that were used).
    """
    file, writer = start_mcap(target, found.library)
    # A complete file's summary declares every schema and channel, also those first written
    # in a chunk that is now lost.
    schemas: dict[int, Schema] = dict(found.schemas) if found.complete else {}
    channels: dict[int, Channel] = dict(found.channels) if found.complete else {}
    passed: list[Damaged] = []
    schema_ids: dict[int, int] = {}  # id in damaged → id in target
    channel_ids: dict[int, int] = {}

    def channel_id(cid: int) -> int:
        if cid not in channel_ids:
            ch = channels[cid]
            if ch.schema_id and ch.schema_id not in schema_ids:
                s = schemas[ch.schema_id]
                schema_ids[ch.schema_id] = writer.register_schema(s.name, s.encoding, s.data)
            channel_ids[cid] = writer.register_channel(
                ch.topic, ch.message_encoding, schema_ids.get(ch.schema_id, 0), ch.metadata)
        return channel_ids[cid]

    n_chunks = used = 0
    for record, inner, end in complete_records(damaged, passed):
        found = inner if inner is not None else [record]
        for r in found:
            if isinstance(r, Schema):
                schemas.setdefault(r.id, r)
            elif isinstance(r, Channel) and (not r.schema_id or r.schema_id in schemas):
                channels.setdefault(r.id, r)
        messages = [r for r in found if isinstance(r, Message)]
        if any(m.channel_id not in channels for m in messages):
            break  # a message on an undeclared channel: damaged
        if isinstance(record, Metadata):
            writer.add_metadata(record.name, record.metadata)
        for m in messages:
            writer.add_message(channel_id(m.channel_id), m.log_time, m.data, m.publish_time,
                               m.sequence)
        if inner is not None:
            writer.flush()  # keep the original chunking
            n_chunks += 1
        used = end
    for cid in channels:  # channels declared but never used still belong in the bag
        channel_id(cid)
    if passed:
        writer.add_metadata(LOST_RECORD, {"spans": json.dumps([[d.start, d.end] for d in passed])})
        lost += passed
    finish_mcap(file, writer)
    return n_chunks, used
