"""Writing a rosbag2 bag in MCAP: :class:`BagWriter`. No ROS here.

What :class:`BagWriter` writes is what ``ros2 bag record -s mcap --storage-preset-profile
zstd_fast`` writes on Jazzy, so that ``ros2 bag info/play``, Foxglove, the ``mcap`` tools and
the ``rosbags`` library open it (the MCAP container is the ``mcap`` library's:
:mod:`pam_arm_bag.mcap_files`):

- a folder ``<name>/`` (never an existing one) holding ``<name>_0.mcap`` and, once closed,
  ``metadata.yaml`` (rosbag2 metadata version 9, laid out as yaml-cpp emits it:
  :mod:`pam_arm_bag.metadata`);
- MCAP profile ``ros2``; one schema per type, encoding ``ros2msg``, whose data is the type's
  full definition as rosbag2 builds it (:mod:`pam_arm_common.msgdefs`);
- one channel per topic, encoding ``cdr``, with the metadata ``offered_qos_profiles`` (the
  publishers' QoS, YAML, version 9 form) and ``topic_type_hash`` (``RIHS01_…``). A topic's
  schema and channel are registered when its first message arrives (so they carry the QoS and
  hash known then, and land in that message's chunk, as libmcap does); topics that never got a
  message are registered at close and are in the summary only;
- messages as received (serialized CDR, untouched), log time = receive time, publish time =
  the source timestamp, sequence = the publisher's sequence number modulo 2³² (rosbag2
  writes 0; readers ignore it, and it lets a reader see gaps);
- zstd chunks of at most 768 KiB (libmcap's default, which ``zstd_fast`` keeps) with their
  CRC, closed after ``chunk_seconds`` (1 s) of log time or wall time, whichever comes first,
  and handed to the OS, so that a killed recorder loses at most the chunk it was filling.
  The library compresses at zstd's default level 3 (its writer has no level option) where
  ``zstd_fast`` uses −5: twice the compression time (about 1 ms per MB of chunk data here,
  0.1 % of a core for the 1 kHz graph) for 20–40 % smaller files; readers do not care;
- a metadata record ``rosbag2`` with the serialized bag metadata at open and at close, as
  rosbag2's ``SequentialWriter`` writes them; the library's summary section (schemas,
  channels, statistics, chunk and metadata indexes, footer CRC);
- node parameter snapshots as metadata records (:mod:`pam_arm_bag.parameters`).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pam_arm_bag.errors import BagError, BagExistsError
from pam_arm_bag.mcap_files import CHUNK_SIZE, LIBRARY, finish_mcap, start_mcap
from pam_arm_bag.metadata import (
    ROSBAG2_RECORD,
    TopicInfo,
    bag_metadata,
    default_ros_distro,
    emit,
    qos_to_yaml,
    write_metadata_yaml,
)
from pam_arm_bag.parameters import PARAMETERS_RECORD, parameters_record
from pam_arm_common.msgdefs import message_definition, type_hash
from pam_arm_common.qos import Qos

__all__ = ["BagWriter"]


@dataclass
class _WriterTopic:
    info: TopicInfo
    channel_id: int = 0  #: 0 until the first message registers the channel
    count: int = 0


class BagWriter:
    """Write a rosbag2 MCAP bag folder; see the module docstring for the layout.

    ``folder`` must not exist (:class:`BagExistsError` otherwise; its parent is created).
    Not thread safe: call it from one thread (the recorder's executor).

    Parameters
    ----------
    folder : path of the bag folder to create; the file is ``<folder name>_0.mcap``.
    chunk_size : close a chunk at this many uncompressed bytes.
    chunk_seconds : close a chunk once it spans this much log time [s], or has been open this
        long in wall time [s], so that a killed recorder loses at most that much.
    compression : ``"zstd"`` (rosbag2's ``zstd_fast``) or ``""`` (none).
    custom_data : rosbag2's ``custom_data`` key/values for ``metadata.yaml``.
    ros_distro : the ``ros_distro`` the metadata names; None = ``$ROS_DISTRO`` or jazzy.
    """

    def __init__(self, folder: str | os.PathLike, *, chunk_size: int = CHUNK_SIZE,
                 chunk_seconds: float = 1.0, compression: str = "zstd",
                 custom_data: Mapping[str, str] | None = None,
                 ros_distro: str | None = None) -> None:
        self.folder = Path(folder)
        if self.folder.exists():
            raise BagExistsError(f"{self.folder} already exists: a bag is never written over; "
                                 f"choose another output")
        self.folder.parent.mkdir(parents=True, exist_ok=True)
        self.folder.mkdir()
        self.file_name = f"{self.folder.resolve().name or 'bag'}_0.mcap"
        self._file, self._mcap = start_mcap(self.folder / self.file_name, LIBRARY, chunk_size,
                                            compression)
        self.custom_data = dict(custom_data or {})
        self.ros_distro = ros_distro if ros_distro is not None else default_ros_distro()
        self.closed = False
        self.message_count = 0
        self._start = self._end = 0  # log time span of the messages [ns]
        self._topics: dict[str, _WriterTopic] = {}
        self._schema_ids: dict[str, int] = {}  # type → schema id
        # the open chunk, for closing it by time (the library closes it by size)
        self._chunk_ns, self._chunk_wall = int(chunk_seconds * 1e9), chunk_seconds
        self._chunk_first: int | None = None  # log time span of the chunk's messages [ns] ...
        self._chunk_last = 0
        self._chunk_opened = 0.0  # ... and the monotonic time of its first message [s]
        self._written = self._file.tell()  # bytes in the file: a change = a chunk was written
        # rosbag2's SequentialWriter stores the bag metadata once at open and again at close.
        self._add_metadata(ROSBAG2_RECORD, {"serialized_metadata": emit(self._metadata(False))})

    # topics
    def add_topic(self, name: str, type: str, offered_qos_profiles: Sequence[Qos] = (),
                  type_description_hash: str | None = None, *,
                  definition: tuple[str, str] | None = None,
                  serialization_format: str = "cdr") -> None:
        """Register a topic (again: nothing changes). The hash defaults to the installed type
        description's, the definition to the installed ``.msg`` files
        (:func:`message_definition`); the MCAP channel is written with the first message.
        """
        existing = self._topics.get(name)
        if existing is not None:
            if existing.info.type != type:
                raise BagError(f"topic {name} is already in the bag as {existing.info.type}, "
                               f"not {type}")
            return
        same_type = next((t.info for t in self._topics.values() if t.info.type == type), None)
        if definition is None:
            definition = ((same_type.definition_encoding, same_type.definition) if same_type
                          else message_definition(type))
        self._topics[name] = _WriterTopic(TopicInfo(
            name=name, type=type, serialization_format=serialization_format,
            offered_qos_profiles=tuple(offered_qos_profiles),
            type_description_hash=(type_hash(type) if type_description_hash is None
                                   else type_description_hash),
            definition_encoding=definition[0], definition=definition[1]))

    def update_topic(self, name: str, *, offered_qos_profiles: Sequence[Qos] | None = None,
                     type_description_hash: str | None = None) -> bool:
        """Change a topic's QoS or hash while its channel is not yet in the file (before its
        first message); returns False (and changes nothing) once it is, so that the channel
        metadata and ``metadata.yaml`` always agree.
        """
        topic = self._topics[name]
        if topic.channel_id:
            return False
        changes: dict[str, Any] = {}
        if offered_qos_profiles is not None:
            changes["offered_qos_profiles"] = tuple(offered_qos_profiles)
        if type_description_hash is not None:
            changes["type_description_hash"] = type_description_hash
        topic.info = dataclasses.replace(topic.info, **changes)
        return True

    def drop_topics(self, names: Iterable[str]) -> None:
        """Leave out topics that have no message yet (e.g. subscribed to before any publisher
        existed, and none came); topics with messages stay.
        """
        for name in names:
            topic = self._topics.get(name)
            if topic is not None and not topic.channel_id:
                del self._topics[name]

    def has_messages(self, name: str) -> bool:
        """True once a message of ``name`` was written."""
        topic = self._topics.get(name)
        return topic is not None and topic.count > 0

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics with their message counts so far."""
        return {name: dataclasses.replace(t.info, message_count=t.count)
                for name, t in self._topics.items()}

    def _register(self, topic: _WriterTopic) -> None:
        info = topic.info
        sid = self._schema_ids.get(info.type)
        if sid is None:
            sid = self._schema_ids[info.type] = self._mcap.register_schema(
                info.type, info.definition_encoding, info.definition.encode("utf-8"))
        topic.channel_id = self._mcap.register_channel(
            info.name, info.serialization_format, sid,
            {"offered_qos_profiles": qos_to_yaml(info.offered_qos_profiles),
             "topic_type_hash": info.type_description_hash})

    # messages
    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized message of ``topic`` (times in ns)."""
        t = self._topics[topic]
        if not t.channel_id:
            self._register(t)
            self._chunk_written()  # registering may close a full chunk
        self._mcap.add_message(t.channel_id, log_time, data,
                               log_time if publish_time is None else publish_time,
                               sequence & 0xFFFFFFFF)
        t.count += 1
        if self.message_count == 0:
            self._start = self._end = log_time
        elif log_time < self._start:
            self._start = log_time
        elif log_time > self._end:
            self._end = log_time
        self.message_count += 1
        if self._chunk_written():
            return  # the library closed the chunk at chunk_size, with this message in it
        if self._chunk_first is None:
            self._chunk_first = self._chunk_last = log_time
            self._chunk_opened = time.monotonic()
        else:
            self._chunk_first = min(self._chunk_first, log_time)
            self._chunk_last = max(self._chunk_last, log_time)
        if (self._chunk_last - self._chunk_first >= self._chunk_ns
                or time.monotonic() - self._chunk_opened >= self._chunk_wall):
            self.flush()

    def _chunk_written(self) -> bool:
        """Whether the file grew since last seen (the library wrote out the open chunk)."""
        written = self._file.tell()
        if written == self._written:
            return False
        self._file.flush()  # to the OS, all of it (a small tail may still be buffered)
        self._written = written
        self._chunk_first = None
        return True

    def poll(self) -> None:
        """Close the open chunk if it has been open ``chunk_seconds`` of wall time: call it
        from a timer so that a quiet or stalled graph still gets its data to disk.
        """
        if (self._chunk_first is not None
                and time.monotonic() - self._chunk_opened >= self._chunk_wall):
            self.flush()

    def flush(self) -> None:
        """Close the open chunk now and hand the file's bytes to the OS."""
        self._mcap.flush()
        self._chunk_written()

    # parameters
    def add_parameters(self, node: str, values: Mapping[str, Any], log_time: int,
                       reason: str = "") -> None:
        """Store a snapshot of all of ``node``'s parameters (values JSON-encodable: bool, int,
        float, str, lists of those, bytes) taken at ``log_time`` [ns].
        """
        self._add_metadata(PARAMETERS_RECORD, parameters_record(node, values, log_time, reason))

    def _add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """A metadata record, written to the OS at once (the open chunk stays open)."""
        self._mcap.add_metadata(name, dict(values))
        self._file.flush()
        self._written = self._file.tell()

    # closing
    def _metadata(self, final: bool) -> dict:
        """The bag metadata: empty at open (as rosbag2 writes it), complete at close."""
        if not final:
            return bag_metadata([], [(self.file_name, 0, 0, 0)], self.custom_data,
                                self.ros_distro)
        topics = sorted(self._topics.values(), key=lambda t: t.channel_id)  # the channels' order
        return bag_metadata([dataclasses.replace(t.info, message_count=t.count) for t in topics],
                            [(self.file_name, self.message_count, self._start, self._end)],
                            self.custom_data, self.ros_distro)

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml``; the bag is then complete."""
        if self.closed:
            return
        self.closed = True
        self.flush()
        for topic in self._topics.values():
            if not topic.channel_id:  # no message: in the summary only
                self._register(topic)
        self._add_metadata(ROSBAG2_RECORD, {"serialized_metadata": emit(self._metadata(True))})
        finish_mcap(self._file, self._mcap)
        write_metadata_yaml(self.folder, self._metadata(True))

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
