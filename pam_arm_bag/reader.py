"""Reading a rosbag2 bag in MCAP: :class:`BagReader` and the :class:`BagMessage` it yields.
No ROS here.

:class:`BagReader` reads any rosbag2 MCAP bag (a folder or a bare ``.mcap``, split bags too):
topics, QoS, type hashes, definitions, stored parameters (:mod:`pam_arm_bag.parameters`), and
messages as a generator, in log-time order. Problems raise a :class:`BagError` subclass whose
message is one line saying what is wrong and what to do; a bag whose recorder was killed is
made readable again by :func:`pam_arm_bag.reindex.reindex`.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import json
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

import yaml
from mcap.reader import make_reader
from mcap.records import Message

from pam_arm_bag.errors import (
    BagNotFoundError,
    CorruptBagError,
    EmptyBagError,
    NotMcapError,
    one_line,
)
from pam_arm_bag.mcap_files import (
    LOST_RECORD,
    Damaged,
    McapFile,
    complete_records,
    damaged_chunks,
    file_messages,
    read_mcap,
    split_files,
)
from pam_arm_bag.metadata import ROSBAG2_RECORD, TopicInfo, qos_from_yaml
from pam_arm_bag.parameters import PARAMETERS_RECORD, ParameterSnapshot, snapshot_from_record

__all__ = ["BagReader", "BagMessage"]


class BagMessage(NamedTuple):
    """One message: ``data`` is the serialized CDR as recorded; times in ns."""

    topic: str
    type: str
    data: bytes
    log_time: int  #: receive time on the recorder's clock (sim or wall time)
    publish_time: int  #: source timestamp set by the publisher's middleware (wall time)
    sequence: int = 0


def _file_messages(file: McapFile, topics: set[str] | None, start: int | None, stop: int | None,
                   log_time_order: bool) -> Iterator[BagMessage]:
    """The messages of one file; CorruptBagError for a chunk that cannot be read."""
    names = {cid: (ch.topic, file.schemas[ch.schema_id].name if ch.schema_id in file.schemas
                   else "") for cid, ch in file.channels.items()}
    try:
        if file.indexed and not log_time_order:
            wanted = None if topics is None else {cid for cid, (topic, _) in names.items()
                                                  if topic in topics}
            for cid, sequence, log_time, publish_time, data in file_messages(file.path, wanted):
                if (start is None or log_time >= start) and (stop is None or log_time < stop):
                    topic, type_name = names[cid]
                    yield BagMessage(topic, type_name, data, log_time, publish_time, sequence)
            return
        if file.indexed:
            with open(file.path, "rb") as f:
                for _, channel, m in make_reader(f, validate_crcs=True).iter_messages(
                        topics, log_time_order=log_time_order, starting_at=start,
                        ending_before=stop):
                    topic, type_name = names[channel.id]
                    yield BagMessage(topic, type_name, m.data, m.log_time, m.publish_time,
                                     m.sequence)
            return
        # Without indexes, what is complete of the data section, sorted in memory if asked.
        found = []
        for record, inner, _ in complete_records(file.path):
            for m in inner if inner is not None else (record,):
                if (isinstance(m, Message) and (start is None or m.log_time >= start)
                        and (stop is None or m.log_time < stop)):
                    topic, type_name = names[m.channel_id]
                    if topics is None or topic in topics:
                        found.append(BagMessage(topic, type_name, m.data, m.log_time,
                                                m.publish_time, m.sequence))
        yield from sorted(found, key=_log_time) if log_time_order else found
    except CorruptBagError:
        raise
    except Exception as exc:  # whatever the decoder met
        raise CorruptBagError(f"{file.path}: unreadable data ({one_line(exc)})") from None


def _log_time(message: BagMessage) -> int:
    return message.log_time


def _bag_files(path: Path, metadata_yaml: bool = True) -> tuple[list[Path], dict | None]:
    """The MCAP files of a bag (a folder, with or without ``metadata.yaml``, or a ``.mcap``)
    in their order, and the ``rosbag2_bagfile_information`` of its ``metadata.yaml`` (None
    without one, or when ``metadata_yaml`` is False: the files are then found by name).
    """
    if not path.exists():
        raise BagNotFoundError(f"{path}: no such bag (file or folder)")
    if path.is_file():
        return [path], None
    meta = None
    yaml_path = path / "metadata.yaml"
    if metadata_yaml and yaml_path.is_file():
        try:
            meta = (yaml.safe_load(yaml_path.read_text(encoding="utf-8")) or {}).get(
                "rosbag2_bagfile_information")
        except (yaml.YAMLError, AttributeError, UnicodeDecodeError) as exc:
            raise CorruptBagError(f"{yaml_path}: not rosbag2 metadata ({one_line(exc)})") from exc
        if not isinstance(meta, dict):
            raise CorruptBagError(f"{yaml_path}: no rosbag2_bagfile_information in it")
        storage = meta.get("storage_identifier")
        if storage != "mcap":
            raise NotMcapError(f"{path}: storage {storage!r}; only MCAP bags are read here")
        files = [path / Path(p).name for p in meta.get("relative_file_paths") or ()]
        missing = [str(f) for f in files if not f.exists()]
        if missing:
            raise BagNotFoundError(f"{path}: metadata.yaml names missing files: "
                                   f"{', '.join(missing)}")
        if files:
            return files, meta
    files = split_files(path)
    if not files:
        raise EmptyBagError(f"{path}: no .mcap file in this folder: not a bag, or nothing "
                            f"was recorded")
    return files, meta


class BagReader:
    """Read a rosbag2 MCAP bag: a folder (with or without ``metadata.yaml``) or a ``.mcap``.

    Raises a :class:`BagError` subclass at construction if the bag cannot be read (missing,
    empty, not MCAP, wrong profile, truncated: see :func:`pam_arm_bag.reindex.reindex`). With
    ``allow_truncated=True`` a cut-off file is read up to its last complete chunk; with
    ``metadata_yaml=False`` a folder's ``metadata.yaml`` is not read (reindex rewrites it).
    Usable as a context manager; :meth:`messages` is a generator.

    Parameters
    ----------
    path : str or os.PathLike
        The bag folder or a ``.mcap`` file.
    allow_truncated : bool
        Read a cut-off file up to its last complete chunk instead of refusing it.
    metadata_yaml : bool
        Read a folder's ``metadata.yaml`` (False: only the MCAP files).
    """

    def __init__(self, path: str | os.PathLike, *, allow_truncated: bool = False,
                 metadata_yaml: bool = True) -> None:
        self.path = Path(path)
        self.files, self.metadata_yaml = _bag_files(self.path, metadata_yaml)
        self._files = [read_mcap(p, allow_truncated) for p in self.files]
        self.topics: dict[str, TopicInfo] = {}
        for file in self._files:
            for cid, ch in file.channels.items():
                schema = file.schemas.get(ch.schema_id)
                try:
                    qos = qos_from_yaml(ch.metadata.get("offered_qos_profiles", ""))
                except ValueError as exc:
                    raise CorruptBagError(f"{file.path}: channel {ch.topic}: {exc}") from None
                count = file.counts.get(cid, 0)
                previous = self.topics.get(ch.topic)
                if previous is not None:  # split bags: the first file's, with the total count
                    self.topics[ch.topic] = dataclasses.replace(
                        previous, message_count=previous.message_count + count)
                    continue
                self.topics[ch.topic] = TopicInfo(
                    name=ch.topic, type=schema.name if schema else "",
                    serialization_format=ch.message_encoding, offered_qos_profiles=qos,
                    type_description_hash=ch.metadata.get("topic_type_hash", ""),
                    message_count=count, definition_encoding=schema.encoding if schema else "",
                    definition=schema.data.decode("utf-8", errors="replace") if schema else "")

    # summary
    @property
    def complete(self) -> bool:
        """False when a file lacks its footer (only with ``allow_truncated=True``)."""
        return all(f.complete for f in self._files)

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self._files)

    @property
    def start_time(self) -> int | None:
        """Earliest log time [ns], None for a bag without messages."""
        return min((f.start for f in self._files if f.message_count), default=None)

    @property
    def end_time(self) -> int | None:
        return max((f.end for f in self._files if f.message_count), default=None)

    @property
    def duration(self) -> int:
        """End minus start log time [ns] (0 without messages)."""
        return (self.end_time - self.start_time) if self.message_count else 0

    @property
    def library(self) -> str:
        return self._files[0].library

    @property
    def size(self) -> int:
        """Bytes of the bag files."""
        return sum(f.size for f in self._files)

    @property
    def file_entries(self) -> list[tuple[str, int, int, int]]:
        """(file name, message count, first and last log time [ns]) of each file, as
        :func:`pam_arm_bag.metadata.bag_metadata` takes them.
        """
        return [f.entry for f in self._files]

    @property
    def records(self) -> list[tuple[str, dict]]:
        """Every MCAP metadata record ``(name, {key: value})``, in file order."""
        return [m for f in self._files for m in f.metadata]

    def rosbag2_metadata(self) -> dict:
        """The last ``rosbag2`` metadata record's bag metadata ({} when none is readable)."""
        for name, values in reversed(self.records):
            if name == ROSBAG2_RECORD and values.get("serialized_metadata"):
                try:
                    meta = yaml.safe_load(values["serialized_metadata"])
                except yaml.YAMLError:
                    continue
                if isinstance(meta, dict):
                    return meta
        return {}

    @property
    def ros_distro(self) -> str:
        if self.metadata_yaml and self.metadata_yaml.get("ros_distro"):
            return str(self.metadata_yaml["ros_distro"])
        for name, values in reversed(self.records):
            if name == ROSBAG2_RECORD and "ROS_DISTRO" in values:  # rosbag2 before Jazzy
                return values["ROS_DISTRO"]
        return str(self.rosbag2_metadata().get("ros_distro") or "")

    def parameter_snapshots(self) -> list[ParameterSnapshot]:
        """Every stored parameter snapshot, in the order they were taken."""
        return [snapshot_from_record(values) for name, values in self.records
                if name == PARAMETERS_RECORD]

    def damaged_chunks(self) -> list[tuple[Path, Damaged]]:
        """(file, chunk) of every chunk whose bytes do not check out (each is decompressed
        and its CRC checked: about the cost of reading the bag once).
        """
        return [(f.path, d) for f in self._files if f.complete for d in damaged_chunks(f.path)]

    def lost_spans(self) -> list[tuple[int, int]]:
        """The [first, last] log times [ns] of the chunks that ``pam-arm bag reindex``
        passed over as damaged, in time order.
        """
        spans = [tuple(span) for name, values in self.records if name == LOST_RECORD
                 for span in json.loads(values.get("spans", "[]"))]
        return sorted(spans)

    def parameters(self) -> dict[str, dict]:
        """Node (fully qualified name) → its latest parameters."""
        return {snap.node: snap.values for snap in self.parameter_snapshots()}

    # messages
    def messages(self, topics: Iterable[str] | None = None, *, start: int | None = None,
                 stop: int | None = None, order: str = "log_time") -> Iterator[BagMessage]:
        """Yield the messages of ``topics`` (all when None) with ``start <= log_time < stop``.

        ``order="log_time"`` (what ``ros2 bag play`` uses; equal times keep file order) or
        ``"file"`` (as written). A chunk that cannot be read raises :class:`CorruptBagError`.
        """
        if order not in ("log_time", "file"):
            raise ValueError(f"order = {order!r}: must be 'log_time' or 'file'")
        if start is not None and stop is not None and stop <= start:
            return
        wanted = None if topics is None else set(topics)
        by_time = order == "log_time"
        streams = [_file_messages(f, wanted, start, stop, by_time) for f in self._files
                   if f.message_count]
        yield from heapq.merge(*streams, key=_log_time) if by_time else itertools.chain(*streams)

    def close(self) -> None:
        """Nothing to release: each read opens the file it needs (kept for ``with``)."""

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
