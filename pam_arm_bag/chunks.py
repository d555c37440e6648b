"""The messages of an MCAP file read chunk by chunk with a few C calls per record. No ROS here.

The ``mcap`` library parses each record through a stream of Python reads: about 30 µs a
message here, 9 s for the 360 000 messages of a 60 s run. A chunk's records have fixed
headers (MCAP spec: opcode u8, length u64; a Message is channel u16, sequence u32, log and
publish time u64, then its data), so this reader decompresses a chunk once, checks its CRC,
and slices the messages out of the bytes. It reads the data section from the start, in file
order, and stops at its end; a file cut off by a killed writer is the library's business
(:func:`pam_arm_bag.mcap_files.complete_records`).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import lz4.frame
import zstandard

from pam_arm_bag.errors import CorruptBagError

__all__ = ["records", "file_messages", "Damaged", "damaged_chunks", "LOST_RECORD"]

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
