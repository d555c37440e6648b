"""One MCAP file of a bag, below the bag level: creating and finishing one, reading its
header and summary, and the records a killed writer left complete. No ROS here.

The MCAP container is the ``mcap`` library's (``mcap.writer.Writer``, ``mcap.reader``,
``mcap.stream_reader``); the writer, the reader and reindex share these helpers, and
:mod:`pam_arm_bag.writer` describes what makes such a file a rosbag2 bag.

The messages of a file in file order are read by :func:`file_messages`, which slices them out
of each decompressed chunk with a few C calls a record: the ``mcap`` library parses each
record through a stream of Python reads, about 30 µs a message, 9 s for the 360 000 messages
of a 60 s run. It checks each chunk's CRC; :func:`damaged_chunks` lists the chunks that fail.
"""

from __future__ import annotations

import os
import re
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import lz4.frame
import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC, CompressionType, Writer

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
           "read_mcap", "complete_records", "split_files", "records", "file_messages",
           "Damaged", "damaged_chunks", "LOST_RECORD"]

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
    is appended to it (a :class:`Damaged`) and passed over instead.
    """
    with open(path, "rb") as f:
        # _Whole is file-like (read(n)), which is all the stream reader uses.
        records = StreamReader(_Whole(f), emit_chunks=True).records  # type: ignore[arg-type]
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
    if summary is not None and stats is not None and (summary.channels
                                                      or not stats.channel_count):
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


# -- the chunks, read fast ---------------------------------------------------------------

#: The MCAP metadata record in which reindex keeps the log times of the chunks it passed
#: over as damaged: ``spans``, a JSON list of [first, last] log times [ns].
LOST_RECORD = "pam_arm_lost"


class Damaged(NamedTuple):
    """A chunk whose bytes do not check out: where it is, and the log times it held [ns]."""

    offset: int  #: byte offset of the chunk record in its file
    start: int  #: its first and last message's log time [ns]
    end: int

_MAGIC = b"\x89MCAP0\r\n"
_RECORD = struct.Struct("<BQ")
_CHUNK = struct.Struct("<QQQI")  # message start and end time, uncompressed size and CRC
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK_OP, _MESSAGE_OP, _DATA_END_OP, _FOOTER_OP = 0x06, 0x05, 0x0F, 0x02


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        return lz4.frame.decompress(data)
    raise ValueError(f"unknown chunk compression {compression!r}")


def _chunk_records(body: memoryview, path: Path, at: int) -> bytes:
    """The uncompressed records of the chunk whose body starts at file offset ``at``."""
    start, end, size, crc = _CHUNK.unpack_from(body)
    (length,) = struct.unpack_from("<I", body, _CHUNK.size)
    pos = _CHUNK.size + 4
    compression = bytes(body[pos:pos + length]).decode()
    pos += length
    (n,) = struct.unpack_from("<Q", body, pos)
    records = _decompress(compression, bytes(body[pos + 8:pos + 8 + n]), size)
    if len(records) != size or (crc and zlib.crc32(records) != crc):
        raise ValueError(f"log times {start}-{end} ns; crc validation failed")
    return records


def _damaged_error(path: Path, at: int, exc: Exception) -> CorruptBagError:
    return CorruptBagError(f"{path}: the chunk at byte {at - _RECORD.size} is damaged ({exc}): "
                           f"run 'pam-arm bag reindex' to recover the others")


def damaged_chunks(path: Path) -> list[Damaged]:
    """Every chunk of ``path`` whose bytes do not check out (each chunk is decompressed and
    its CRC checked: about the cost of reading the file once).
    """
    found: list[Damaged] = []
    for _ in records(path, found):
        pass
    return found


def records(path: Path, damaged: list[Damaged] | None = None) -> Iterator[bytes]:
    """The records of ``path``'s data section, in file order: each chunk's decompressed and
    CRC-checked, a record outside a chunk as it stands (with its opcode and length).

    A chunk whose bytes do not check out raises :class:`CorruptBagError`, or, given a list
    ``damaged``, is appended to it and passed over.
    """
    data = Path(path).read_bytes()
    if not data.startswith(_MAGIC):
        raise CorruptBagError(f"{path}: not an MCAP file (no magic)")
    view = memoryview(data)
    pos = len(_MAGIC)
    while pos + _RECORD.size <= len(data):
        op, length = _RECORD.unpack_from(data, pos)
        body_at = pos + _RECORD.size
        pos = body_at + length
        if pos > len(data):
            raise CorruptBagError(f"{path}: a record at byte {body_at - _RECORD.size} runs "
                                  f"past the end of the file")
        if op == _CHUNK_OP:
            try:
                block = _chunk_records(view[body_at:pos], path, body_at)
            except Exception as exc:  # a CRC that fails, or whatever the decompressor met
                if damaged is None:
                    raise _damaged_error(path, body_at, exc) from None
                start, end = struct.unpack_from("<QQ", data, body_at)
                damaged.append(Damaged(body_at - _RECORD.size, start, end))
                continue
            yield block
        elif op == _MESSAGE_OP:
            yield bytes(view[body_at - _RECORD.size:pos])
        elif op in (_DATA_END_OP, _FOOTER_OP):
            return


def file_messages(path: Path, channels: set[int] | None) -> Iterator[tuple[int, int, int, int,
                                                                           bytes]]:
    """(channel id, sequence, log time, publish time, data) of each message in ``path``, in
    file order; only those of ``channels`` (all when None).

    Raises :class:`CorruptBagError` at a chunk whose bytes do not check out.
    """
    for block in records(path):
        yield from _messages(block, channels)


def _messages(records: bytes, channels: set[int] | None) -> Iterator[tuple]:
    pos, size = 0, len(records)
    unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE.unpack_from
    head = _MESSAGE.size
    while pos < size:
        op, length = unpack_record(records, pos)
        body = pos + _RECORD.size
        pos = body + length
        if op != _MESSAGE_OP:
            continue
        channel, sequence, log_time, publish_time = unpack_message(records, body)
        if channels is None or channel in channels:
            yield channel, sequence, log_time, publish_time, records[body + head:pos]
