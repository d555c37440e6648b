"""One MCAP file of a bag, below the bag level: creating and finishing one, reading its
header and summary, and the records a killed writer left complete. No ROS here.

The MCAP container is the ``mcap`` library's (``mcap.writer.Writer``, ``mcap.reader``,
``mcap.stream_reader``); the writer, the reader and reindex share these helpers, and
:mod:`pam_arm_bag.writer` describes what makes such a file a rosbag2 bag.
"""

from __future__ import annotations

import os
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC, CompressionType, Writer

from pam_arm_bag.chunks import Damaged
from pam_arm_bag.errors import (
    BagNotFoundError,
    CorruptBagError,
    EmptyBagError,
    NotMcapError,
    TruncatedBagError,
    WrongProfileError,
    one_line,
)

__all__ = ["CHUNK_SIZE", "LIBRARY", "McapFile", "start_mcap", "finish_mcap",
           "read_mcap", "complete_records", "split_files"]

#: The MCAP profile of rosbag2 bags.
PROFILE = "ros2"
#: libmcap's default chunk size, which rosbag2's storage presets keep [bytes, uncompressed].
CHUNK_SIZE = 768 * 1024

try:
    from importlib.metadata import version as _version

    #: The header's ``library``: this project's version and the mcap library's.
    LIBRARY = f"pam-arm {_version('pam-arm')}; {LIBRARY_IDENTIFIER}"
except Exception:  # pragma: no cover - not installed as a distribution
    LIBRARY = f"pam-arm; {LIBRARY_IDENTIFIER}"


def start_mcap(path: Path, library: str, chunk_size: int = CHUNK_SIZE,
               compression: str = "zstd") -> tuple[BinaryIO, Writer]:
    """A new MCAP file (never over an existing one: FileExistsError) and its started writer."""
    file = open(path, "xb")
    writer = Writer(file, chunk_size=chunk_size, compression=(
        CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE))
    writer.start(profile=PROFILE, library=library)
    return file, writer


def finish_mcap(file: BinaryIO, writer: Writer) -> None:
    """Write the summary and footer, and the file to disk."""
    writer.finish()
    file.flush()
    os.fsync(file.fileno())
    file.close()


@dataclass
class McapFile:
    """What one MCAP file of a bag holds: from its summary, or from its data section read up
    to the first record that is cut off or damaged.
    """

    path: Path
    size: int
    library: str
    complete: bool  #: it ends with its footer
    indexed: bool  #: it has a summary with chunk indexes: the library seeks its messages
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    counts: dict[int, int]  #: messages per channel id
    start: int  #: first and last log time [ns] (0 without messages)
    end: int
    metadata: list[tuple[str, dict]]  #: the metadata records, in file order

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    @property
    def entry(self) -> tuple[str, int, int, int]:
        """(file name, message count, first and last log time [ns]), as
        :func:`pam_arm_bag.metadata.bag_metadata` takes a file.
        """
        return self.path.name, self.message_count, self.start, self.end


class _Whole:
    """A file whose reads return all that was asked or raise EndOfFile. The stream reader
    reads what there is, and would hand on a record cut off by the end of the file.
    """

    def __init__(self, file: BinaryIO) -> None:
        self.file = file

    def read(self, n: int) -> bytes:
        data = self.file.read(n)
        if len(data) < n:
            raise EndOfFile()
        return data


def complete_records(path: Path, damaged: list | None = None
                     ) -> Iterator[tuple[Any, list | None, int]]:
    """``(record, records in it, end offset)`` of each record from the header on that is
    complete and valid (a chunk: decompressed, its CRC checked, its records parsed; the others
    get None), up to the data end or the first one that is not: what a killed writer left.

    Given a list ``damaged``, a chunk whose record is whole but whose bytes do not check out
    is appended to it (a :class:`pam_arm_bag.chunks.Damaged`) and passed over instead.
    """
    with open(path, "rb") as f:
        records = StreamReader(_Whole(f), emit_chunks=True).records
        while True:
            offset = f.tell()
            try:
                record = next(records)
            except Exception:  # the end, cut off, or damaged (any decoder's error): stop there
                return
            inner = None
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # a CRC that fails, or whatever the decompressor met
                    if damaged is None:
                        return
                    damaged.append(Damaged(offset, record.message_start_time,
                                           record.message_end_time))
                    continue
            if isinstance(record, (DataEnd, Footer)):
                return
            yield record, inner, f.tell()


def read_mcap(path: Path, allow_truncated: bool = False) -> McapFile:
    """Read one file's header and summary (or its data section); BagError when it is not a
    readable rosbag2 MCAP file.
    """
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise BagNotFoundError(f"{path}: no such bag file") from None
    if size == 0:
        raise EmptyBagError(f"{path}: empty file (0 bytes): nothing was recorded")
    with open(path, "rb") as f:
        if f.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
            raise NotMcapError(f"{path}: not an MCAP file (it does not start with the MCAP "
                               f"magic)")
        f.seek(-len(MCAP0_MAGIC), os.SEEK_END)
        complete = size > 2 * len(MCAP0_MAGIC) and f.read() == MCAP0_MAGIC
        f.seek(0)
        reader = make_reader(f)
        try:
            header = reader.get_header()
        except (EndOfFile, struct.error, UnicodeDecodeError):
            raise TruncatedBagError(f"{path}: cut off inside the MCAP header") from None
        except McapError:
            raise NotMcapError(f"{path}: no MCAP header record after the magic") from None
        if header.profile != PROFILE:
            raise WrongProfileError(f"{path}: MCAP profile {header.profile!r}, not a rosbag2 "
                                    f"bag (profile {PROFILE!r})")
        if not complete and not allow_truncated:
            raise TruncatedBagError(
                f"{path}: the file ends before its footer: the recording was cut off (killed "
                f"or crashed); recover it with `pam-arm bag reindex {path.parent}`")
        summary = None
        if complete:
            try:
                summary = reader.get_summary()
                metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()
                            ] if summary is not None else []
            except Exception as exc:  # whatever the decoder met
                raise CorruptBagError(f"{path}: unreadable summary section "
                                      f"({one_line(exc)})") from None
    stats = summary.statistics if summary is not None else None
    if stats is not None and (summary.channels or not stats.channel_count):
        counts = {cid: n for cid, n in stats.channel_message_counts.items() if n}
        return McapFile(path, size, header.library, True, bool(summary.chunk_indexes),
                        summary.schemas, summary.channels, counts, stats.message_start_time,
                        stats.message_end_time, metadata)
    return _scan(McapFile(path, size, header.library, complete, False, {}, {}, {}, 0, 0, []))


def _scan(file: McapFile) -> McapFile:
    """``file`` filled from its data section: no summary (or one without statistics), or a
    file cut off.
    """
    for record, inner, _ in complete_records(file.path):
        for r in inner if inner is not None else (record,):
            if isinstance(r, Message):
                file.start = r.log_time if not file.counts else min(file.start, r.log_time)
                file.end = r.log_time if not file.counts else max(file.end, r.log_time)
                file.counts[r.channel_id] = file.counts.get(r.channel_id, 0) + 1
            elif isinstance(r, Schema):
                file.schemas.setdefault(r.id, r)
            elif isinstance(r, Channel):
                file.channels.setdefault(r.id, r)
            elif isinstance(r, Metadata):
                file.metadata.append((r.name, dict(r.metadata)))
    return file


def _split_index(path: Path) -> tuple:
    m = re.search(r"_(\d+)\.mcap$", path.name)
    return (0, int(m.group(1)), path.name) if m else (1, 0, path.name)


def split_files(folder: Path) -> list[Path]:
    """The ``.mcap`` files of a folder in the order of a split bag (``<name>_0.mcap``,
    ``<name>_1.mcap`` …, then any others by name).
    """
    return sorted(folder.glob("*.mcap"), key=_split_index)
