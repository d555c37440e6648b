"""rosbag2 bags in MCAP: a writer, a reader, a recovery tool and ``bag info``. No ROS here.

What :class:`BagWriter` writes is what ``ros2 bag record -s mcap --storage-preset-profile
zstd_fast`` writes on Jazzy, so that ``ros2 bag info/play``, Foxglove, the ``mcap`` tools and
the ``rosbags`` library open it:

- a folder ``<name>/`` (never an existing one) holding ``<name>_0.mcap`` and, once closed,
  ``metadata.yaml`` (rosbag2 metadata version 9, laid out as yaml-cpp emits it);
- MCAP profile ``ros2``; one schema per type, encoding ``ros2msg``, whose data is the type's
  ``.msg`` text followed by every type it depends on, each after a line of 80 ``=`` and a
  ``MSG: pkg/Type`` line, in the order rosbag2's ``LocalMessageDefinitionSource`` gives;
- one channel per topic, encoding ``cdr``, with the metadata ``offered_qos_profiles`` (the
  publishers' QoS, YAML, version 9 form) and ``topic_type_hash`` (``RIHS01_…``); the channel
  and its schema are written into the chunk of the topic's first message, as libmcap does;
- messages as received (serialized CDR, untouched), log time = receive time, publish time =
  the source timestamp, sequence = the publisher's sequence number (rosbag2 writes 0; readers
  ignore it, and it lets a reader see gaps);
- zstd chunks at level −5 (libmcap's ``Fastest``, the ``zstd_fast`` preset), closed at
  768 KiB or after ``chunk_seconds`` (1 s) of log time or wall time, whichever comes first,
  and flushed to the OS, so that a killed recorder loses at most the chunk it was filling.
  Unlike ``zstd_fast`` the chunk CRC is written: :func:`reindex` uses it to trust a chunk;
- a metadata record ``rosbag2`` with the serialized bag metadata at open and at close, as
  rosbag2's ``SequentialWriter`` writes them; a summary section with schemas, channels,
  statistics, chunk and metadata indexes, and the footer CRC.

Node parameters (a pam-arm extension that other tools skip): each snapshot of one node's
parameters is an MCAP metadata record named ``ros_parameters`` (:data:`PARAMETERS_RECORD`)
with the keys ``node`` (the node's fully qualified name), ``log_time`` (ns, on the bag's
log-time axis), ``reason`` (why it was taken, e.g. ``start`` or ``parameter_event``) and one
key ``param:<name>`` per parameter whose value is the parameter value in JSON (``0.001``,
``"lockstep"``, ``[0.02, 0.05]``, ``true``). A snapshot holds the node's full parameter set at
that time; the latest snapshot of a node is its state at the end of the run. ``mcap info``
and Foxglove's metadata panel show them as they are.

:class:`BagReader` reads any rosbag2 MCAP bag (a folder or a bare ``.mcap``): topics, QoS,
type hashes, definitions, stored parameters, and messages as a generator, in log-time order.
Problems raise a :class:`BagError` subclass whose message is one line saying what is wrong
and what to do. :func:`reindex` rebuilds a readable bag after the recorder was killed (no
summary, no footer, no ``metadata.yaml``) from every complete chunk, keeping the damaged file.
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import mmap
import os
import re
import struct
import sys
import time
import zlib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, NamedTuple, Sequence

import yaml

try:  # the package mcap itself uses; backports/stdlib zstd as a fallback
    import zstandard as _zstd_mod

    def _zstd_compressor(level: int):
        return _zstd_mod.ZstdCompressor(level=level).compress

    def _zstd_decompress(data: bytes, size: int) -> bytes:
        return _zstd_mod.ZstdDecompressor().decompress(data, max_output_size=size)
except ImportError:  # pragma: no cover - depends on what is installed
    try:
        from compression import zstd as _zstd_mod  # Python >= 3.14
    except ImportError:
        from backports import zstd as _zstd_mod

    def _zstd_compressor(level: int):
        return lambda data: _zstd_mod.compress(data, level=level)

    def _zstd_decompress(data: bytes, size: int) -> bytes:
        return _zstd_mod.decompress(data)

__all__ = [
    "BagError", "BagNotFoundError", "BagExistsError", "EmptyBagError", "NotMcapError",
    "TruncatedBagError", "WrongProfileError", "CorruptBagError",
    "Qos", "TopicInfo", "BagMessage", "ParameterSnapshot",
    "BagWriter", "BagReader", "read_messages", "reindex", "ReindexResult", "info",
    "message_definition", "type_hash", "PARAMETERS_RECORD", "METADATA_VERSION",
]

#: rosbag2 metadata version written (Jazzy).
METADATA_VERSION = 9
#: Name of the MCAP metadata records holding node parameter snapshots (see the module doc).
PARAMETERS_RECORD = "ros_parameters"
#: The MCAP profile of rosbag2 bags.
PROFILE = "ros2"

_MAGIC = b"\x89MCAP0\r\n"
_INT64_MAX = 2**63 - 1
_DEFAULT_CHUNK_SIZE = 768 * 1024  # libmcap's default, which rosbag2's presets keep
_ZSTD_FASTEST = -5  # libmcap's CompressionLevel::Fastest for zstd
_MIN_COMPRESSION_SIZE = 1024  # libmcap stores smaller chunks uncompressed ...
_MIN_COMPRESSION_RATIO = 1.02  # ... and chunks that compression does not shrink by 2 %

try:
    from importlib.metadata import version as _version

    _LIBRARY = f"pam_arm_sim.bag {_version('pam-arm')}"
except Exception:  # pragma: no cover - not installed as a distribution
    _LIBRARY = "pam_arm_sim.bag"


# --- errors ----------------------------------------------------------------------------------


class BagError(Exception):
    """Base of every error this module raises about a bag; ``str()`` is one line."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The path does not exist."""


class BagExistsError(BagError, FileExistsError):
    """The writer was asked to create a bag where something already is."""


class EmptyBagError(BagError):
    """A zero-length file, or a folder with no bag file in it."""


class NotMcapError(BagError):
    """The file is not MCAP (wrong magic) or the bag uses another storage plugin."""


class WrongProfileError(BagError):
    """An MCAP file that is not a rosbag2 bag (profile other than ``ros2``)."""


class TruncatedBagError(BagError):
    """The file ends before its footer: the recording was cut off."""


class CorruptBagError(BagError):
    """A record that cannot be parsed, or a chunk whose CRC does not match."""


# --- value types -----------------------------------------------------------------------------

#: RMW_DURATION_INFINITE in nanoseconds: {sec: 9223372036, nsec: 854775807}.
INFINITE = _INT64_MAX

# rmw's numbering, used by version <= 8 bags; version 9 writes the names (rmw's
# qos_string_conversions, "unknown" for UNKNOWN).
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
               4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic",
               4: "unknown", 5: "best_available"}


def _policy(value: Any, names: dict[int, str]) -> str:
    if isinstance(value, bool):
        return "unknown"
    if isinstance(value, int):
        return names.get(value, "unknown")
    value = str(value).lower()
    return value if value in names.values() else "unknown"


def _duration_ns(node: Any) -> int:
    if isinstance(node, Mapping):
        sec, nsec = int(node.get("sec", 0)), int(node.get("nsec", 0))
        # Foxy-era bags wrote each RMW's own "infinity"; rosbag2 maps them to infinite.
        if (sec, nsec) in ((0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)):
            return INFINITE
        ns = sec * 1_000_000_000 + nsec
        return min(ns, INFINITE)
    return int(node or 0)


@dataclass(frozen=True)
class Qos:
    """One QoS profile as rosbag2 stores it (policy names as in rmw, durations in ns).

    ``deadline``, ``lifespan``, ``liveliness_lease_duration`` [ns]; :data:`INFINITE` is
    RMW_DURATION_INFINITE and 0 is "unspecified". A publisher's profile seen through
    discovery has ``history = "unknown"`` and ``depth = 0`` on Fast DDS.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: int = INFINITE
    lifespan: int = INFINITE
    liveliness: str = "automatic"
    liveliness_lease_duration: int = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def to_node(self) -> dict:
        """The YAML mapping rosbag2 (version 9) writes for this profile."""
        def duration(ns: int) -> dict:
            return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": duration(self.deadline),
            "lifespan": duration(self.lifespan),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": duration(self.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions),
        }

    @classmethod
    def from_node(cls, node: Mapping) -> "Qos":
        """From a mapping in version 9 (names) or version <= 8 (rmw numbers) form."""
        return cls(
            history=_policy(node.get("history", 1), _HISTORY),
            depth=int(node.get("depth", 0)),
            reliability=_policy(node.get("reliability", 1), _RELIABILITY),
            durability=_policy(node.get("durability", 2), _DURABILITY),
            deadline=_duration_ns(node.get("deadline")),
            lifespan=_duration_ns(node.get("lifespan")),
            liveliness=_policy(node.get("liveliness", 1), _LIVELINESS),
            liveliness_lease_duration=_duration_ns(node.get("liveliness_lease_duration")),
            avoid_ros_namespace_conventions=bool(node.get("avoid_ros_namespace_conventions",
                                                          False)),
        )


def qos_to_yaml(profiles: Sequence[Qos]) -> str:
    """``offered_qos_profiles`` as rosbag2 puts it in the channel metadata (YAML::Dump)."""
    return _emit([q.to_node() for q in profiles], 0)


def qos_from_yaml(text: str) -> tuple[Qos, ...]:
    """Parse a channel's ``offered_qos_profiles`` (any metadata version)."""
    if not text:
        return ()
    try:
        nodes = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CorruptBagError(f"offered_qos_profiles is not YAML: {exc}".replace("\n", " "))
    return tuple(Qos.from_node(n) for n in nodes or () if isinstance(n, Mapping))


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag: what ``metadata.yaml`` and the MCAP channel say about it."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[Qos, ...] = ()
    type_description_hash: str = ""
    message_count: int = 0
    definition_encoding: str = ""  #: ``ros2msg``, ``ros2idl`` or ``unknown``
    definition: str = ""  #: the schema text (full definition with dependencies)


class BagMessage(NamedTuple):
    """One message: ``data`` is the serialized CDR as recorded; times in ns."""

    topic: str
    type: str
    data: bytes
    log_time: int  #: receive time on the recorder's clock (sim or wall time)
    publish_time: int  #: source timestamp set by the publisher's middleware (wall time)
    sequence: int = 0


@dataclass(frozen=True)
class ParameterSnapshot:
    """All parameters of one node at one time (``log_time`` [ns] on the bag's log axis)."""

    node: str
    log_time: int
    reason: str
    values: dict


# --- message definitions and type hashes (what rosbag2 reads from the ament index) -----------

# rosbag2's regexes (local_message_definition_source.cpp): a type name, a field type in a
# .msg line, an #include in an .idl file.
_TYPENAME_RE = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$")
_MSG_FIELD_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE_RE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_PRIMITIVES = frozenset(("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string"))
_DELIMITER = "=" * 80 + "\n"
_MAX_DEPTH = 50


def share_directories() -> list[Path]:
    """Where installed interface packages are looked for: ``<prefix>/share`` of every
    ``AMENT_PREFIX_PATH`` entry, then of ``sys.prefix`` (the venv, where the Jazzy wheels put
    their ``.msg`` files)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    out: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / "share"
        if share not in out:
            out.append(share)
    return out


def _interface_file(package: str, name: str, suffix: str,
                    shares: Sequence[Path] | None) -> Path | None:
    for share in shares if shares is not None else share_directories():
        path = share / package / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def message_definition(type_name: str, shares: Sequence[Path] | None = None) -> tuple[str, str]:
    """``(encoding, text)`` of the schema rosbag2 Jazzy writes for ``type_name``.

    The ``.msg`` text of the type, then each dependency not yet written, depth first in
    sorted order, after ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n"``; types with no ``.msg``
    fall back to their ``.idl`` files (``ros2idl``, ``IDL:`` headers), as rosbag2 does.
    ``("unknown", "")`` when nothing is found (rosbag2 then records an empty definition).
    Service types (``/srv/``) are not handled.
    """
    if "/srv/" in type_name:
        return "unknown", ""
    for fmt, suffix, encoding in (("MSG", ".msg", "ros2msg"), ("IDL", ".idl", "ros2idl")):
        try:
            text = _full_text(type_name, fmt, suffix, shares)
        except (LookupError, RecursionError):
            continue
        if fmt == "IDL":
            text = f"{_DELIMITER}IDL: {type_name}\n{text}"
        return encoding, text
    return "unknown", ""


def _full_text(root: str, fmt: str, suffix: str, shares: Sequence[Path] | None) -> str:
    seen: set[str] = set()

    def load(type_name: str) -> tuple[str, list[str]]:
        match = _TYPENAME_RE.match(type_name)
        if not match:
            raise LookupError(type_name)
        package, name = match.groups()
        path = _interface_file(package, name, suffix, shares)
        if path is None:
            raise LookupError(type_name)
        text = path.read_text(encoding="utf-8")
        if fmt == "MSG":
            deps = set()
            for m in _MSG_FIELD_RE.finditer(text):
                t = m.group(1)
                if t in _PRIMITIVES:
                    continue
                deps.add(t if "/" in t else f"{package}/{t}")
        else:
            deps = {m.group(1) for m in _IDL_INCLUDE_RE.finditer(text)}
        return text, sorted(deps)  # std::set order

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"definition of {root} nests too deep")
        text, deps = load(type_name)
        out = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                out.append(f"\n{_DELIMITER}{fmt}: {dep}\n")
                out.append(append(dep, depth - 1))
        return "".join(out)

    return append(root, _MAX_DEPTH)


def type_hash(type_name: str, shares: Sequence[Path] | None = None) -> str:
    """The ``RIHS01_…`` type description hash of ``type_name`` from the installed
    ``share/<pkg>/msg/<Type>.json`` type description, or ``""`` when it is not installed."""
    match = _TYPENAME_RE.match(type_name)
    if not match:
        return ""
    package, name = match.groups()
    path = _interface_file(package, name, ".json", shares)
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text(encoding="utf-8")).get("type_hashes", [])
    except (OSError, ValueError):
        return ""
    full = f"{package}/msg/{name}"
    for entry in hashes:
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


# --- YAML as yaml-cpp emits it ---------------------------------------------------------------

_PLAIN_RE = re.compile(r"^[A-Za-z0-9_/][A-Za-z0-9_/.\-+: ]*$")
_YAML_WORDS = frozenset(("y", "n", "yes", "no", "true", "false", "on", "off", "null", "~"))


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if (text and _PLAIN_RE.match(text) and not text.endswith((" ", ":"))
            and ": " not in text and text.lower() not in _YAML_WORDS):
        return text
    return json.dumps(text, ensure_ascii=False)


def _emit(node: Any, indent: int) -> str:
    """Block-style YAML of nested dicts/lists/scalars, laid out like yaml-cpp: 2-space
    indents, ``- `` items, ``[]`` / ``~`` for empty lists / maps, no final newline."""
    return "\n".join(_emit_lines(node, indent))


def _emit_lines(node: Any, indent: int) -> list[str]:
    pad = " " * indent
    if isinstance(node, Mapping):
        if not node:
            return [pad + "~"]
        lines = []
        for key, value in node.items():
            if isinstance(value, (Mapping, list, tuple)):
                if not value and isinstance(value, Mapping):
                    lines.append(f"{pad}{key}: ~")  # yaml-cpp: an empty map is a null node
                elif not value:
                    lines.append(f"{pad}{key}:")
                    lines.append(pad + "  []")
                else:
                    lines.append(f"{pad}{key}:")
                    lines.extend(_emit_lines(value, indent + 2))
            else:
                lines.append(f"{pad}{key}: {_scalar(value)}")
        return lines
    if isinstance(node, (list, tuple)):
        if not node:
            return [pad + "[]"]
        lines = []
        for item in node:
            if isinstance(item, (Mapping, list, tuple)) and item:
                sub = _emit_lines(item, indent + 2)
                sub[0] = pad + "- " + sub[0][indent + 2:]
                lines.extend(sub)
            else:
                nested = isinstance(item, (Mapping, list, tuple))
                lines.append(f"{pad}- {'[]' if nested else _scalar(item)}")
        return lines
    return [pad + _scalar(node)]


def _bag_metadata_node(*, storage: str, duration: int, start: int, count: int,
                       topics: Sequence[TopicInfo], files: Sequence[dict],
                       custom_data: Mapping[str, str], ros_distro: str) -> dict:
    """rosbag2's ``BagMetadata`` (version 9) as the nested mapping yaml-cpp encodes."""
    return {
        "version": METADATA_VERSION,
        "storage_identifier": storage,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": [q.to_node() for q in t.offered_qos_profiles],
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": [
            {
                "path": f["path"],
                "starting_time": {"nanoseconds_since_epoch": f["starting_time"]},
                "duration": {"nanoseconds": f["duration"]},
                "message_count": f["message_count"],
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else {},
        "ros_distro": ros_distro,
    }


def _ros_distro() -> str:
    # The ROS wheels this project pins are Jazzy's; a sourced ROS install sets ROS_DISTRO.
    return os.environ.get("ROS_DISTRO") or "jazzy"


# --- MCAP records ----------------------------------------------------------------------------

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_ATTACHMENT, _OP_ATTACHMENT_INDEX = 7, 8, 9, 10
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = \
    11, 12, 13, 14, 15

_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_FOOTER = struct.Struct("<BQQQI")
_FOOTER_SIZE = _FOOTER.size + len(_MAGIC)


def _s(text: str) -> bytes:
    raw = text.encode("utf-8")
    return _U32.pack(len(raw)) + raw


def _b32(data: bytes) -> bytes:
    return _U32.pack(len(data)) + data


def _string_map(values: Mapping[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in values.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD_HEAD.pack(opcode, len(body)) + body


def _schema_record(sid: int, name: str, encoding: str, data: bytes) -> bytes:
    return _record(_OP_SCHEMA, _U16.pack(sid) + _s(name) + _s(encoding) + _b32(data))


def _channel_record(cid: int, sid: int, topic: str, encoding: str,
                    metadata: Mapping[str, str]) -> bytes:
    return _record(_OP_CHANNEL, _U16.pack(cid) + _U16.pack(sid) + _s(topic) + _s(encoding)
                   + _string_map(metadata))


def _metadata_record(name: str, values: Mapping[str, str]) -> bytes:
    return _record(_OP_METADATA, _s(name) + _string_map(values))


class _Cursor:
    """Reads MCAP primitives from a buffer; IndexError/struct.error past the end."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf, pos: int = 0, end: int | None = None) -> None:
        self.buf, self.pos, self.end = buf, pos, len(buf) if end is None else end

    def take(self, n: int):
        if self.pos + n > self.end:
            raise IndexError("record body too short")
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def u8(self) -> int:
        return self.take(1)[0]

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self.take(8))[0]

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode("utf-8", errors="replace")

    def bytes32(self) -> bytes:
        return bytes(self.take(self.u32()))

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        sub = _Cursor(self.buf, self.pos, self.pos + n)
        if sub.end > self.end:
            raise IndexError("map too long")
        out = {}
        while sub.pos < sub.end:
            key = sub.string()
            out[key] = sub.string()
        self.pos += n
        return out


@dataclass
class _Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class _Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


def _parse_schema(body) -> _Schema:
    c = _Cursor(body)
    return _Schema(c.u16(), c.string(), c.string(), c.bytes32())


def _parse_channel(body) -> _Channel:
    c = _Cursor(body)
    return _Channel(c.u16(), c.u16(), c.string(), c.string(), c.string_map())


def _parse_metadata(body) -> tuple[str, dict]:
    c = _Cursor(body)
    return c.string(), c.string_map()


@dataclass
class _Chunk:
    offset: int
    start: int
    end: int
    uncompressed_size: int
    crc: int
    compression: str
    data: Any  # memoryview into the file


def _parse_chunk(body, offset: int) -> _Chunk:
    c = _Cursor(body)
    start, end, usize, crc = _CHUNK_HEAD.unpack(c.take(_CHUNK_HEAD.size))
    compression = c.string()
    size = c.u64()
    return _Chunk(offset, start, end, usize, crc, compression, c.take(size))


def _chunk_records(chunk: _Chunk, check_crc: bool = True) -> bytes:
    if chunk.compression == "zstd":
        data = _zstd_decompress(bytes(chunk.data), chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame  # only foreign bags use lz4

        data = lz4.frame.decompress(bytes(chunk.data))
    elif chunk.compression == "":
        data = bytes(chunk.data)
    else:
        raise CorruptBagError(f"chunk at byte {chunk.offset}: unknown compression "
                              f"{chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise CorruptBagError(f"chunk at byte {chunk.offset}: {len(data)} bytes after "
                              f"decompression, {chunk.uncompressed_size} announced")
    if check_crc and chunk.crc and zlib.crc32(data) != chunk.crc:
        raise CorruptBagError(f"chunk at byte {chunk.offset}: CRC mismatch")
    return data


def _records(buf, pos: int, end: int) -> Iterator[tuple[int, int, Any]]:
    """(offset, opcode, body) of each complete record in buf[pos:end]; stops at a record
    that does not fit (a cut-off tail)."""
    head = _RECORD_HEAD
    while pos + 9 <= end:
        opcode, length = head.unpack_from(buf, pos)
        body_start = pos + 9
        if body_start + length > end:
            return
        yield pos, opcode, buf[body_start:body_start + length]
        pos = body_start + length


# --- writer ----------------------------------------------------------------------------------


class _McapWriter:
    """An MCAP file in the layout libmcap gives rosbag2 (see the module docstring)."""

    def __init__(self, path: Path, *, chunk_size: int = _DEFAULT_CHUNK_SIZE,
                 chunk_seconds: float = 1.0, compression: str = "zstd",
                 zstd_level: int = _ZSTD_FASTEST, library: str = _LIBRARY) -> None:
        self.path = path
        self._file = open(path, "xb")  # "x": never over an existing file
        self._offset = 0
        self._compress = _zstd_compressor(zstd_level) if compression == "zstd" else None
        self._chunk_size = chunk_size
        self._chunk_ns = int(chunk_seconds * 1e9)
        self._chunk_wall = chunk_seconds
        self.schemas: dict[int, _Schema] = {}
        self.channels: dict[int, _Channel] = {}
        self._next_channel = 1
        self._written_schemas: set[int] = set()
        self._written_channels: set[int] = set()
        self.channel_counts: dict[int, int] = {}
        self.message_count = 0
        self.start = 0
        self.end = 0
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self.metadata_count = 0
        self.chunk_count = 0
        self._reset_chunk()
        self._write(_MAGIC)
        self._write(_record(_OP_HEADER, _s(PROFILE) + _s(library)))

    # chunk state
    def _reset_chunk(self) -> None:
        self._buf = bytearray()
        self._index: dict[int, list[tuple[int, int]]] = {}
        self._chunk_start = _INT64_MAX
        self._chunk_end = 0
        self._chunk_opened = 0.0

    def _write(self, data: bytes) -> None:
        self._file.write(data)
        self._offset += len(data)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = max(self.schemas, default=0) + 1
        self.schemas[sid] = _Schema(sid, name, encoding, data)
        return sid

    def add_channel(self, topic: str, encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> int:
        cid = self._next_channel
        self._next_channel += 1
        self.channels[cid] = _Channel(cid, schema_id, topic, encoding, metadata)
        return cid

    def drop_channel(self, cid: int) -> None:
        """Forget a channel that has no message in the file (and its schema if unused)."""
        if cid in self._written_channels:
            raise ValueError(f"channel {cid} has messages in the file")
        channel = self.channels.pop(cid)
        if all(c.schema_id != channel.schema_id for c in self.channels.values()):
            self.schemas.pop(channel.schema_id, None)

    def channel_written(self, cid: int) -> bool:
        return cid in self._written_channels

    def write_message(self, cid: int, data: bytes, log_time: int, publish_time: int,
                      sequence: int = 0) -> None:
        buf = self._buf
        if cid not in self._written_channels:
            channel = self.channels[cid]
            sid = channel.schema_id
            if sid and sid not in self._written_schemas:
                s = self.schemas[sid]
                buf += _schema_record(s.id, s.name, s.encoding, s.data)
                self._written_schemas.add(sid)
            buf += _channel_record(cid, sid, channel.topic, channel.message_encoding,
                                   channel.metadata)
            self._written_channels.add(cid)
            self.channel_counts[cid] = 0
        if not self._index:
            self._chunk_opened = time.monotonic()
        entries = self._index.get(cid)
        if entries is None:
            entries = self._index[cid] = []
        entries.append((log_time, len(buf)))
        buf += _MESSAGE_HEAD.pack(_OP_MESSAGE, 22 + len(data), cid, sequence & 0xFFFFFFFF,
                                  log_time, publish_time)
        buf += data
        if log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        if self.message_count == 0:
            self.start = self.end = log_time
        else:
            if log_time < self.start:
                self.start = log_time
            if log_time > self.end:
                self.end = log_time
        self.message_count += 1
        self.channel_counts[cid] += 1
        if (len(buf) >= self._chunk_size or self._chunk_end - self._chunk_start >= self._chunk_ns
                or time.monotonic() - self._chunk_opened >= self._chunk_wall):
            self.flush_chunk()

    def chunk_age(self) -> float:
        """Wall seconds since the open chunk got its first message (0 when none)."""
        return time.monotonic() - self._chunk_opened if self._index else 0.0

    def flush_chunk(self) -> None:
        """Write the open chunk (if it has messages) and its message indexes, then hand the
        bytes to the OS so that a killed process keeps them."""
        if not self._index:
            if self._buf:  # channel records with no message cannot be: nothing to do
                self._buf.clear()
            return
        raw = bytes(self._buf)
        compression, payload = "", raw
        if self._compress is not None and len(raw) >= _MIN_COMPRESSION_SIZE:
            packed = self._compress(raw)
            if len(raw) / max(len(packed), 1) >= _MIN_COMPRESSION_RATIO:
                compression, payload = "zstd", packed
        body = (_CHUNK_HEAD.pack(self._chunk_start, self._chunk_end, len(raw), zlib.crc32(raw))
                + _s(compression) + _U64.pack(len(payload)))
        chunk_offset = self._offset
        self._write(_RECORD_HEAD.pack(_OP_CHUNK, len(body) + len(payload)) + body)
        self._write(payload)
        chunk_length = self._offset - chunk_offset
        index_start = self._offset
        offsets = []
        for cid, entries in self._index.items():
            offsets.append((cid, self._offset))
            packed = b"".join(struct.pack("<QQ", t, o) for t, o in entries)
            self._write(_record(_OP_MESSAGE_INDEX, _U16.pack(cid) + _b32(packed)))
        index_length = self._offset - index_start
        offsets_body = b"".join(struct.pack("<HQ", cid, o) for cid, o in offsets)
        self._chunk_indexes.append(_record(_OP_CHUNK_INDEX, b"".join((
            struct.pack("<QQQQ", self._chunk_start, self._chunk_end, chunk_offset, chunk_length),
            _b32(offsets_body), _U64.pack(index_length), _s(compression),
            _U64.pack(len(payload)), _U64.pack(len(raw))))))
        self.chunk_count += 1
        self._reset_chunk()
        self._file.flush()

    def write_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """A metadata record, outside chunks (the open chunk is closed first, as libmcap
        does)."""
        self.flush_chunk()
        offset = self._offset
        record = _metadata_record(name, values)
        self._write(record)
        self._metadata_indexes.append(_record(
            _OP_METADATA_INDEX, struct.pack("<QQ", offset, len(record)) + _s(name)))
        self.metadata_count += 1
        self._file.flush()

    def close(self) -> None:
        """Close the last chunk, write data end, summary, footer and magic."""
        if self._file.closed:
            return
        self.flush_chunk()
        self._write(_record(_OP_DATA_END, _U32.pack(0)))
        summary_start = self._offset
        groups: list[tuple[int, int, int]] = []
        out = bytearray()

        def group(opcode: int, records: Iterable[bytes]) -> None:
            start = summary_start + len(out)
            for r in records:
                out.extend(r)
            if summary_start + len(out) > start:
                groups.append((opcode, start, summary_start + len(out) - start))

        group(_OP_SCHEMA, (_schema_record(s.id, s.name, s.encoding, s.data)
                           for s in self.schemas.values()))
        group(_OP_CHANNEL, (_channel_record(c.id, c.schema_id, c.topic, c.message_encoding,
                                            c.metadata) for c in self.channels.values()))
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in self.channel_counts.items())
        group(_OP_STATISTICS, [_record(_OP_STATISTICS, struct.pack(
            "<QHIIIIQQ", self.message_count, len(self._written_schemas),
            len(self._written_channels), 0, self.metadata_count, self.chunk_count,
            self.start, self.end) + _b32(counts))])
        group(_OP_CHUNK_INDEX, self._chunk_indexes)
        group(_OP_METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + len(out)
        for opcode, start, length in groups:
            out.extend(_record(_OP_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, start, length)))
        crc = zlib.crc32(bytes(out))
        head = struct.pack("<BQQQ", _OP_FOOTER, 20, summary_start, offsets_start)
        crc = zlib.crc32(head, crc)
        self._write(bytes(out))
        self._write(head + _U32.pack(crc))
        self._write(_MAGIC)
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    def abandon(self) -> None:
        """Close the file handle without finishing it (tests simulate a crash with it)."""
        if not self._file.closed:
            self._file.close()


@dataclass
class _WriterTopic:
    info: TopicInfo
    channel_id: int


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
    """

    def __init__(self, folder: str | os.PathLike, *, chunk_size: int = _DEFAULT_CHUNK_SIZE,
                 chunk_seconds: float = 1.0, compression: str = "zstd",
                 custom_data: Mapping[str, str] | None = None, ros_distro: str | None = None,
                 _existing_folder: bool = False) -> None:
        self.folder = Path(folder)
        if not _existing_folder:
            if self.folder.exists():
                raise BagExistsError(f"{self.folder} already exists: a bag is never written over; "
                                     f"choose another output")
            self.folder.parent.mkdir(parents=True, exist_ok=True)
            self.folder.mkdir()
        name = self.folder.resolve().name or "bag"
        self.file_name = f"{name}_0.mcap"
        try:
            self._mcap = _McapWriter(self.folder / self.file_name, chunk_size=chunk_size,
                                     chunk_seconds=chunk_seconds, compression=compression)
        except FileExistsError:
            raise BagExistsError(f"{self.folder / self.file_name} already exists") from None
        self._topics: dict[str, _WriterTopic] = {}
        self._schema_ids: dict[str, int] = {}
        self._by_channel: dict[int, _WriterTopic] = {}
        self.custom_data = dict(custom_data or {})
        self.ros_distro = ros_distro if ros_distro is not None else _ros_distro()
        self.closed = False
        self._snapshots: list[ParameterSnapshot] = []
        # rosbag2's SequentialWriter stores the bag metadata once at open and again at close.
        self._mcap.write_metadata("rosbag2", {"serialized_metadata": self._serialized_metadata()})

    # topics
    def add_topic(self, name: str, type: str, offered_qos_profiles: Sequence[Qos] = (),
                  type_description_hash: str | None = None, *,
                  definition: tuple[str, str] | None = None,
                  serialization_format: str = "cdr") -> int:
        """Register a topic and return its channel id (registering it again returns the same
        id). The hash defaults to the installed type description's, the definition to the
        installed ``.msg`` files (:func:`message_definition`)."""
        existing = self._topics.get(name)
        if existing is not None:
            if existing.info.type != type:
                raise BagError(f"topic {name} is already in the bag as {existing.info.type}, "
                               f"not {type}")
            return existing.channel_id
        sid = self._schema_ids.get(type)
        if definition is None and sid is None:
            definition = message_definition(type)
        if sid is None:
            encoding, text = definition
            sid = self._mcap.add_schema(type, encoding, text.encode("utf-8"))
            self._schema_ids[type] = sid
        schema = self._mcap.schemas[sid]
        info = TopicInfo(name=name, type=type, serialization_format=serialization_format,
                         offered_qos_profiles=tuple(offered_qos_profiles),
                         type_description_hash=(type_hash(type) if type_description_hash is None
                                                else type_description_hash),
                         definition_encoding=schema.encoding,
                         definition=schema.data.decode("utf-8", errors="replace"))
        cid = self._mcap.add_channel(name, serialization_format, sid, self._channel_metadata(info))
        topic = _WriterTopic(info, cid)
        self._topics[name] = topic
        self._by_channel[cid] = topic
        return cid

    def update_topic(self, name: str, *, offered_qos_profiles: Sequence[Qos] | None = None,
                     type_description_hash: str | None = None) -> bool:
        """Change a topic's QoS or hash while its channel is not yet in the file (before its
        first message); returns False (and changes nothing) once it is, so that the channel
        metadata and ``metadata.yaml`` always agree."""
        topic = self._topics[name]
        if self._mcap.channel_written(topic.channel_id):
            return False
        changes = {}
        if offered_qos_profiles is not None:
            changes["offered_qos_profiles"] = tuple(offered_qos_profiles)
        if type_description_hash is not None:
            changes["type_description_hash"] = type_description_hash
        topic.info = dataclasses.replace(topic.info, **changes)
        self._mcap.channels[topic.channel_id].metadata = self._channel_metadata(topic.info)
        return True

    def drop_topics(self, names: Iterable[str]) -> None:
        """Leave out topics that have no message yet (e.g. subscribed to before any publisher
        existed, and none came); topics with messages stay."""
        for name in names:
            topic = self._topics.get(name)
            if topic is None or self._mcap.channel_written(topic.channel_id):
                continue
            del self._topics[name]
            del self._by_channel[topic.channel_id]
            schema_id = self._mcap.channels[topic.channel_id].schema_id
            self._mcap.drop_channel(topic.channel_id)
            if schema_id not in self._mcap.schemas:
                self._schema_ids.pop(topic.info.type, None)

    def has_messages(self, name: str) -> bool:
        """True once a message of ``name`` was written."""
        topic = self._topics.get(name)
        return topic is not None and self._mcap.channel_written(topic.channel_id)

    @staticmethod
    def _channel_metadata(info: TopicInfo) -> dict[str, str]:
        return {"offered_qos_profiles": qos_to_yaml(info.offered_qos_profiles),
                "topic_type_hash": info.type_description_hash}

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics with their message counts so far."""
        counts = self._mcap.channel_counts
        return {name: dataclasses.replace(t.info, message_count=counts.get(t.channel_id, 0))
                for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        return self._mcap.message_count

    # messages
    def write(self, topic: str | int, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized message (``topic`` by name or channel id; times in ns)."""
        cid = topic if isinstance(topic, int) else self._topics[topic].channel_id
        self._mcap.write_message(cid, data, log_time,
                                 log_time if publish_time is None else publish_time, sequence)

    def poll(self) -> None:
        """Close the open chunk if it has been open ``chunk_seconds`` of wall time: call it
        from a timer so that a quiet or stalled graph still gets its data to disk."""
        if self._mcap.chunk_age() >= self._mcap._chunk_wall:
            self._mcap.flush_chunk()

    def flush(self) -> None:
        """Close the open chunk now."""
        self._mcap.flush_chunk()

    # parameters
    def add_parameters(self, node: str, values: Mapping[str, Any], log_time: int,
                       reason: str = "") -> None:
        """Store a snapshot of all of ``node``'s parameters (values JSON-encodable: bool, int,
        float, str, lists of those, bytes) taken at ``log_time`` [ns]."""
        record = {"node": node, "log_time": str(int(log_time)), "reason": reason}
        clean = {}
        for name, value in values.items():
            value = list(value) if isinstance(value, (bytes, bytearray, tuple)) else value
            if hasattr(value, "tolist"):  # array.array, numpy
                value = value.tolist()
            clean[name] = value
            record[f"param:{name}"] = json.dumps(value)
        self._mcap.write_metadata(PARAMETERS_RECORD, record)
        self._snapshots.append(ParameterSnapshot(node, int(log_time), reason, clean))

    # closing
    def _files(self) -> list[dict]:
        m = self._mcap
        return [{"path": self.file_name,
                 "starting_time": m.start if m.message_count else _INT64_MAX,
                 "duration": m.end - m.start if m.message_count else 0,
                 "message_count": m.message_count}]

    def _metadata_node(self, final: bool) -> dict:
        m = self._mcap
        return _bag_metadata_node(
            storage="mcap", duration=m.end - m.start if m.message_count else 0,
            start=m.start if m.message_count else _INT64_MAX,
            count=m.message_count if final else 0,
            topics=list(self.topics.values()) if final else [],
            files=self._files() if final else [{"path": self.file_name,
                                                "starting_time": _INT64_MAX,
                                                "duration": 0, "message_count": 0}],
            custom_data=self.custom_data, ros_distro=self.ros_distro)

    def _serialized_metadata(self, final: bool = False) -> str:
        return _emit(self._metadata_node(final), 0)

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml``; the bag is then complete."""
        if self.closed:
            return
        self.closed = True
        self._mcap.flush_chunk()
        self._mcap.write_metadata("rosbag2", {"serialized_metadata":
                                              self._serialized_metadata(final=True)})
        self._mcap.close()
        _write_metadata_yaml(self.folder, self._metadata_node(final=True))

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _write_metadata_yaml(folder: Path, node: dict) -> None:
    text = _emit({"rosbag2_bagfile_information": node}, 0)
    tmp = folder / "metadata.yaml.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, folder / "metadata.yaml")  # never a half-written metadata.yaml


# --- reader ----------------------------------------------------------------------------------


@dataclass
class _FileScan:
    """What one MCAP file holds, from its summary or a scan of its data section."""

    path: Path
    buf: Any
    size: int
    library: str
    data_start: int
    data_end: int  # where data records stop (DataEnd, or the end of what is complete)
    complete: bool  # footer and summary present
    schemas: dict[int, _Schema] = field(default_factory=dict)
    channels: dict[int, _Channel] = field(default_factory=dict)
    counts: dict[int, int] | None = None
    message_count: int | None = None
    start: int | None = None
    end: int | None = None
    metadata: list[tuple[str, dict]] = field(default_factory=list)


def _open_mcap(path: Path, *, allow_truncated: bool = False) -> _FileScan:
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise BagNotFoundError(f"{path}: no such bag file") from None
    if size == 0:
        raise EmptyBagError(f"{path}: empty file (0 bytes): nothing was recorded")
    with open(path, "rb") as f:
        buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    if size < len(_MAGIC) or buf[:len(_MAGIC)] != _MAGIC:
        raise NotMcapError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    pos = len(_MAGIC)
    if size < pos + 9:
        raise TruncatedBagError(f"{path}: cut off inside the MCAP header")
    opcode, length = _RECORD_HEAD.unpack_from(buf, pos)
    if opcode != _OP_HEADER or pos + 9 + length > size:
        raise (NotMcapError(f"{path}: no MCAP header record after the magic") if
               opcode != _OP_HEADER else TruncatedBagError(f"{path}: cut off inside the header"))
    c = _Cursor(buf, pos + 9, pos + 9 + length)
    try:
        profile, library = c.string(), c.string()
    except IndexError:
        raise CorruptBagError(f"{path}: unreadable MCAP header") from None
    if profile != PROFILE:
        raise WrongProfileError(f"{path}: MCAP profile {profile!r}, not a rosbag2 bag "
                                f"(profile {PROFILE!r})")
    data_start = pos + 9 + length
    scan = _FileScan(path, buf, size, library, data_start, size, False)
    footer_pos = size - _FOOTER_SIZE
    if (footer_pos >= data_start and buf[size - len(_MAGIC):] == _MAGIC
            and buf[footer_pos] == _OP_FOOTER):
        _, _, summary_start, offsets_start, _crc = _FOOTER.unpack_from(buf, footer_pos)
        if summary_start and data_start <= summary_start <= footer_pos:
            try:
                _read_summary(scan, summary_start, footer_pos)
                scan.complete = True
            except (IndexError, struct.error, UnicodeDecodeError) as exc:
                raise CorruptBagError(f"{path}: unreadable summary section ({exc})") from None
        elif summary_start == 0:
            scan.complete = True  # a valid file without summary: scan it
            scan.data_end = footer_pos
            _scan_data_definitions(scan)
    if not scan.complete:
        if not allow_truncated:
            raise TruncatedBagError(
                f"{path}: the file ends before its footer: the recording was cut off (killed or "
                f"crashed); recover it with `pam-arm bag reindex {path.parent}`")
        _scan_data_definitions(scan)
    return scan


def _read_summary(scan: _FileScan, start: int, end: int) -> None:
    buf = scan.buf
    for offset, opcode, body in _records(buf, start, end):
        if opcode == _OP_SCHEMA:
            s = _parse_schema(body)
            scan.schemas[s.id] = s
        elif opcode == _OP_CHANNEL:
            ch = _parse_channel(body)
            scan.channels[ch.id] = ch
        elif opcode == _OP_STATISTICS:
            c = _Cursor(body)
            scan.message_count = c.u64()
            c.u16(), c.u32(), c.u32(), c.u32(), c.u32()
            scan.start, scan.end = c.u64(), c.u64()
            n = c.u32()
            scan.counts = {}
            for _ in range(n // 10):
                cid = c.u16()
                scan.counts[cid] = c.u64()
        elif opcode == _OP_METADATA_INDEX:
            c = _Cursor(body)
            moff, mlen = c.u64(), c.u64()
            _, mop, mbody = next(_records(buf, moff, moff + mlen))
            if mop == _OP_METADATA:
                scan.metadata.append(_parse_metadata(mbody))
    # where the data section ends: the DataEnd record just before the summary
    scan.data_end = start
    if not scan.channels or scan.counts is None:
        _scan_data_definitions(scan)


def _scan_data_definitions(scan: _FileScan) -> None:
    """Fill schemas, channels, metadata and counts from the data section (summary-less or
    truncated files): every complete record, stopping at the first one that is not."""
    counts: dict[int, int] = {}
    metadata: list[tuple[str, dict]] = []
    start = end = None
    total = 0
    complete_end = scan.data_start
    for offset, opcode, body in _records(scan.buf, scan.data_start, scan.data_end):
        try:
            if opcode == _OP_DATA_END:
                complete_end = offset
                break
            if opcode == _OP_SCHEMA:
                s = _parse_schema(body)
                scan.schemas.setdefault(s.id, s)
            elif opcode == _OP_CHANNEL:
                ch = _parse_channel(body)
                scan.channels.setdefault(ch.id, ch)
            elif opcode == _OP_METADATA:
                metadata.append(_parse_metadata(body))
            elif opcode in (_OP_CHUNK, _OP_MESSAGE):
                for cid, log_time, *_ in _messages_in(scan, opcode, body, offset):
                    counts[cid] = counts.get(cid, 0) + 1
                    total += 1
                    start = log_time if start is None else min(start, log_time)
                    end = log_time if end is None else max(end, log_time)
        except Exception:  # a damaged record (any decoder's error): what follows is not trusted
            break
        complete_end = offset + 9 + len(body)
    scan.data_end = complete_end
    if not scan.metadata:
        scan.metadata = metadata
    if scan.counts is None or not scan.complete:
        scan.counts, scan.message_count = counts, total
        scan.start, scan.end = start, end


def _messages_in(scan: _FileScan, opcode: int, body, offset: int):
    """(channel id, log time, publish time, sequence, data) of a Message or Chunk record;
    schema/channel records inside chunks are registered on the way."""
    if opcode == _OP_MESSAGE:
        cid, seq, log_time, pub = struct.unpack_from("<HIQQ", body, 0)
        yield cid, log_time, pub, seq, bytes(body[22:])
        return
    chunk = _parse_chunk(body, offset)
    data = memoryview(_chunk_records(chunk))
    for _, op, rec in _records(data, 0, len(data)):
        if op == _OP_MESSAGE:
            cid, seq, log_time, pub = struct.unpack_from("<HIQQ", rec, 0)
            yield cid, log_time, pub, seq, bytes(rec[22:])
        elif op == _OP_SCHEMA:
            s = _parse_schema(rec)
            scan.schemas.setdefault(s.id, s)
        elif op == _OP_CHANNEL:
            ch = _parse_channel(rec)
            scan.channels.setdefault(ch.id, ch)


def _bag_files(path: Path) -> tuple[list[Path], dict | None]:
    if not path.exists():
        raise BagNotFoundError(f"{path}: no such bag (file or folder)")
    if path.is_file():
        return [path], None
    meta = None
    yaml_path = path / "metadata.yaml"
    if yaml_path.is_file():
        try:
            meta = (yaml.safe_load(yaml_path.read_text(encoding="utf-8")) or {}).get(
                "rosbag2_bagfile_information")
        except (yaml.YAMLError, AttributeError) as exc:
            raise CorruptBagError(f"{yaml_path}: not rosbag2 metadata ({exc})".replace("\n", " "))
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
    files = sorted(path.glob("*.mcap"), key=lambda p: _split_index(p.name))
    if not files:
        raise EmptyBagError(f"{path}: no .mcap file in this folder: not a bag, or nothing "
                            f"was recorded")
    return files, meta


def _split_index(name: str) -> tuple:
    m = re.search(r"_(\d+)\.mcap$", name)
    return (0, int(m.group(1)), name) if m else (1, 0, name)


class BagReader:
    """Read a rosbag2 MCAP bag: a folder (with or without ``metadata.yaml``) or a ``.mcap``.

    Raises a :class:`BagError` subclass at construction if the bag cannot be read (missing,
    empty, not MCAP, wrong profile, truncated: see :func:`reindex`). Usable as a context
    manager; :meth:`messages` is a generator.
    """

    def __init__(self, path: str | os.PathLike, *, allow_truncated: bool = False) -> None:
        self.path = Path(path)
        self.files, self.metadata_yaml = _bag_files(self.path)
        self._scans = [_open_mcap(p, allow_truncated=allow_truncated) for p in self.files]
        self.topics: dict[str, TopicInfo] = {}
        self._channel_topics: list[dict[int, TopicInfo]] = []
        for scan in self._scans:
            by_id = {}
            for cid, ch in scan.channels.items():
                schema = scan.schemas.get(ch.schema_id)
                info = TopicInfo(
                    name=ch.topic, type=schema.name if schema else "",
                    serialization_format=ch.message_encoding,
                    offered_qos_profiles=qos_from_yaml(ch.metadata.get("offered_qos_profiles", "")),
                    type_description_hash=ch.metadata.get("topic_type_hash", ""),
                    message_count=(scan.counts or {}).get(cid, 0),
                    definition_encoding=schema.encoding if schema else "",
                    definition=schema.data.decode("utf-8", errors="replace") if schema else "")
                by_id[cid] = info
                previous = self.topics.get(ch.topic)
                if previous is not None:
                    info = dataclasses.replace(
                        previous, message_count=previous.message_count + info.message_count)
                self.topics[ch.topic] = info
            self._channel_topics.append(by_id)

    # summary
    @property
    def complete(self) -> bool:
        """False when a file lacks its footer (only with ``allow_truncated=True``)."""
        return all(s.complete for s in self._scans)

    @property
    def message_count(self) -> int:
        return sum(s.message_count or 0 for s in self._scans)

    @property
    def start_time(self) -> int | None:
        """Earliest log time [ns], None for a bag without messages."""
        times = [s.start for s in self._scans if s.message_count]
        return min(times) if times else None

    @property
    def end_time(self) -> int | None:
        times = [s.end for s in self._scans if s.message_count]
        return max(times) if times else None

    @property
    def duration(self) -> int:
        """End minus start log time [ns] (0 without messages)."""
        return (self.end_time - self.start_time) if self.message_count else 0

    @property
    def library(self) -> str:
        return self._scans[0].library

    @property
    def size(self) -> int:
        """Bytes of the bag files."""
        return sum(s.size for s in self._scans)

    @property
    def records(self) -> list[tuple[str, dict]]:
        """Every MCAP metadata record ``(name, {key: value})``, in file order."""
        return [m for s in self._scans for m in s.metadata]

    @property
    def ros_distro(self) -> str:
        if self.metadata_yaml and self.metadata_yaml.get("ros_distro"):
            return str(self.metadata_yaml["ros_distro"])
        for name, values in reversed(self.records):
            if name == "rosbag2":
                if "ROS_DISTRO" in values:
                    return values["ROS_DISTRO"]
                try:
                    meta = yaml.safe_load(values.get("serialized_metadata", "")) or {}
                except yaml.YAMLError:
                    continue
                if meta.get("ros_distro"):
                    return str(meta["ros_distro"])
        return ""

    def parameter_snapshots(self) -> list[ParameterSnapshot]:
        """Every stored parameter snapshot, in the order they were taken."""
        out = []
        for name, values in self.records:
            if name != PARAMETERS_RECORD:
                continue
            params = {}
            for key, text in values.items():
                if key.startswith("param:"):
                    try:
                        params[key[6:]] = json.loads(text)
                    except ValueError:
                        params[key[6:]] = text
            try:
                stamp = int(values.get("log_time", "0"))
            except ValueError:
                stamp = 0
            out.append(ParameterSnapshot(values.get("node", ""), stamp,
                                         values.get("reason", ""), params))
        return out

    def parameters(self) -> dict[str, dict]:
        """Node (fully qualified name) → its latest parameters."""
        out: dict[str, dict] = {}
        for snap in self.parameter_snapshots():
            out[snap.node] = snap.values
        return out

    # messages
    def messages(self, topics: Iterable[str] | None = None, *, start: int | None = None,
                 stop: int | None = None, order: str = "log_time") -> Iterator[BagMessage]:
        """Yield the messages of ``topics`` (all when None) with ``start <= log_time < stop``.

        ``order="log_time"`` (what ``ros2 bag play`` uses; equal times keep file order) or
        ``"file"`` (as written). A chunk that cannot be read raises :class:`CorruptBagError`.
        """
        wanted = None if topics is None else set(topics)
        if order not in ("log_time", "file"):
            raise ValueError(f"order = {order!r}: must be 'log_time' or 'file'")
        blocks = self._blocks(wanted, start, stop, sort=order == "log_time")
        if order == "file":
            for _, items in blocks:
                for item in items:
                    yield item[2]
            return
        # k-way merge: a block's messages are never earlier than the block's start time
        heap: list = []
        pending = iter(blocks)
        nxt = next(pending, None)
        while heap or nxt is not None:
            while nxt is not None and (not heap or nxt[0] <= heap[0][0]):
                for item in nxt[1]:
                    heapq.heappush(heap, item)
                nxt = next(pending, None)
            yield heapq.heappop(heap)[2]

    def _blocks(self, wanted, start, stop, sort: bool = True):
        """(block start time, sorted [(log_time, serial, BagMessage)]) per chunk/message."""
        serial = 0
        for scan, by_id in zip(self._scans, self._channel_topics):
            if not scan.message_count:
                continue
            for offset, opcode, body in _records(scan.buf, scan.data_start, scan.data_end):
                if opcode not in (_OP_CHUNK, _OP_MESSAGE):
                    if opcode == _OP_DATA_END:
                        break
                    continue
                if opcode == _OP_CHUNK:
                    c_start, c_end = struct.unpack_from("<QQ", body, 0)
                    if ((stop is not None and c_start >= stop)
                            or (start is not None and c_end < start)):
                        continue
                items = []
                try:
                    for cid, log_time, pub, seq, data in _messages_in(scan, opcode, body, offset):
                        if (start is not None and log_time < start) or (
                                stop is not None and log_time >= stop):
                            continue
                        info = by_id.get(cid)
                        if info is None:
                            ch = scan.channels.get(cid)
                            if ch is None:
                                raise CorruptBagError(f"{scan.path}: message on undeclared "
                                                      f"channel {cid}")
                            info = by_id[cid] = TopicInfo(ch.topic, scan.schemas.get(
                                ch.schema_id, _Schema(0, "", "", b"")).name)
                        if wanted is not None and info.name not in wanted:
                            continue
                        items.append((log_time, serial, BagMessage(info.name, info.type, data,
                                                                   log_time, pub, seq)))
                        serial += 1
                except (IndexError, struct.error) as exc:
                    raise CorruptBagError(f"{scan.path}: damaged record at byte {offset} "
                                          f"({exc})") from None
                if items:
                    if sort:
                        items.sort()
                    yield items[0][0], items

    def close(self) -> None:
        for scan in self._scans:
            try:
                scan.buf.close()
            except (BufferError, ValueError):
                pass  # a memoryview into it is still alive; the GC closes it later

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_messages(path: str | os.PathLike, topics: Iterable[str] | None = None
                  ) -> Iterator[BagMessage]:
    """Messages of a bag in log-time order (see :meth:`BagReader.messages`)."""
    with BagReader(path) as reader:
        yield from reader.messages(topics)


# --- recovery --------------------------------------------------------------------------------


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

    def __str__(self) -> str:
        if not self.rebuilt:
            what = "metadata.yaml rewritten" if self.metadata_written else "nothing to do"
            return f"{self.folder}: every file was complete; {what} ({self.messages} messages)"
        kept = ", ".join(p.name for p in self.kept)
        return (f"{self.folder}: recovered {self.messages} messages from {self.chunks} complete "
                f"chunks; {self.discarded_bytes} bytes at the end held nothing complete; "
                f"damaged original kept as {kept}")


def reindex(path: str | os.PathLike) -> ReindexResult:
    """Make a bag readable again after its recorder died (SIGKILL, power loss).

    Every MCAP file of the bag folder (or the bare ``.mcap``, whose folder is used) that
    lacks its footer is rebuilt from every complete, CRC-valid record before the first damaged
    or cut-off one: schemas, channels, messages of complete chunks, metadata records
    (parameters, rosbag2's). The damaged original is renamed to ``<name>.mcap.damaged``
    beside the new file (never deleted; an earlier one is never overwritten: reindex refuses).
    ``metadata.yaml`` is then written from the files (a previous one is kept as
    ``metadata.yaml.orig``), as ``ros2 bag reindex`` does, unless a bare ``.mcap`` was given
    that shares its folder with other ``.mcap`` files. Complete files are not touched.
    """
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f"{path}: no such bag (file or folder)")
    folder = path.parent if path.is_file() else path
    if path.is_file():
        files = [path]
    else:
        files = sorted((p for p in folder.glob("*.mcap")), key=lambda p: _split_index(p.name))
        if not files:
            raise EmptyBagError(f"{folder}: no .mcap file in this folder: nothing to reindex")
    rebuilt, kept = [], []
    chunks = discarded = 0
    for file in files:
        scan = _open_mcap(file, allow_truncated=True)
        if scan.complete:
            scan.buf.close()
            continue
        damaged = file.with_name(file.name + ".damaged")
        if damaged.exists():
            raise BagExistsError(f"{damaged} already exists: an earlier reindex kept it; move "
                                 f"it away first")
        n_chunks, end = _rebuild(scan, damaged)
        chunks += n_chunks
        discarded += scan.size - end
        scan.buf.close()
        rebuilt.append(file)
        kept.append(damaged)
    with BagReader(path if path.is_file() else folder) as reader:
        # rosbag2 (reindexer) keeps the recording's own settings from its metadata record
        meta = {}
        for name, values in reversed(reader.records):
            if name == "rosbag2" and values.get("serialized_metadata"):
                try:
                    meta = yaml.safe_load(values["serialized_metadata"]) or {}
                except yaml.YAMLError:
                    meta = {}
                break
        files_node = []
        for scan in reader._scans:
            files_node.append({
                "path": scan.path.name,
                "starting_time": scan.start if scan.message_count else _INT64_MAX,
                "duration": (scan.end - scan.start) if scan.message_count else 0,
                "message_count": scan.message_count or 0})
        node = _bag_metadata_node(
            storage="mcap", duration=reader.duration,
            start=reader.start_time if reader.message_count else _INT64_MAX,
            count=reader.message_count, topics=list(reader.topics.values()), files=files_node,
            custom_data=meta.get("custom_data") or {}, ros_distro=str(
                meta.get("ros_distro") or reader.ros_distro or _ros_distro()))
        messages = reader.message_count
    # A bare .mcap among other files is not a bag folder: no metadata.yaml for it then.
    is_bag_folder = not path.is_file() or [p.name for p in folder.glob("*.mcap")] == [path.name]
    if is_bag_folder:
        yaml_path = folder / "metadata.yaml"
        if yaml_path.exists() and not (folder / "metadata.yaml.orig").exists():
            os.replace(yaml_path, folder / "metadata.yaml.orig")
        _write_metadata_yaml(folder, node)
    return ReindexResult(folder, rebuilt, kept, messages, chunks, discarded, is_bag_folder)


def _rebuild(scan: _FileScan, damaged: Path) -> tuple[int, int]:
    """Rename ``scan.path`` to ``damaged`` and write a complete file in its place from what is
    complete in it. Returns (chunks recovered, bytes of the original that were used)."""
    target = scan.path
    os.rename(target, damaged)
    writer = _McapWriter(target, library=scan.library)
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    schemas: dict[int, _Schema] = {}
    channels: dict[int, _Channel] = {}

    def channel_id(cid: int) -> int:
        if cid not in channel_map:
            ch = channels.get(cid) or scan.channels.get(cid)
            if ch is None:
                raise CorruptBagError(f"message on undeclared channel {cid}")
            sid = 0
            if ch.schema_id:
                if ch.schema_id not in schema_map:
                    s = schemas.get(ch.schema_id) or scan.schemas[ch.schema_id]
                    schema_map[ch.schema_id] = writer.add_schema(s.name, s.encoding, s.data)
                sid = schema_map[ch.schema_id]
            channel_map[cid] = writer.add_channel(ch.topic, ch.message_encoding, sid,
                                                  dict(ch.metadata))
        return channel_map[cid]

    n_chunks = 0
    used = scan.data_start
    for offset, opcode, body in _records(scan.buf, scan.data_start, scan.size):
        try:
            if opcode == _OP_DATA_END:
                break
            if opcode == _OP_SCHEMA:
                s = _parse_schema(body)
                schemas.setdefault(s.id, s)
            elif opcode == _OP_CHANNEL:
                ch = _parse_channel(body)
                channels.setdefault(ch.id, ch)
            elif opcode == _OP_METADATA:
                name, values = _parse_metadata(body)
                writer.write_metadata(name, values)
            elif opcode == _OP_MESSAGE:
                cid, seq, log_time, pub = struct.unpack_from("<HIQQ", body, 0)
                writer.write_message(channel_id(cid), bytes(body[22:]), log_time, pub, seq)
            elif opcode == _OP_CHUNK:
                chunk = _parse_chunk(body, offset)
                data = memoryview(_chunk_records(chunk))  # raises on a damaged chunk: stop
                found = []
                for _, op, rec in _records(data, 0, len(data)):
                    if op == _OP_SCHEMA:
                        s = _parse_schema(rec)
                        schemas.setdefault(s.id, s)
                    elif op == _OP_CHANNEL:
                        ch = _parse_channel(rec)
                        channels.setdefault(ch.id, ch)
                    elif op == _OP_MESSAGE:
                        found.append(struct.unpack_from("<HIQQ", rec, 0) + (bytes(rec[22:]),))
                for cid, seq, log_time, pub, payload in found:
                    writer.write_message(channel_id(cid), payload, log_time, pub, seq)
                writer.flush_chunk()  # keep the original chunking
                n_chunks += 1
        except Exception:  # any decoder's error: the record is damaged, stop trusting the rest
            break
        used = offset + 9 + len(body)
    # channels declared but never used still belong in the bag (rosbag2 lists them)
    for cid in sorted(set(channels) | set(scan.channels)):
        try:
            channel_id(cid)
        except (CorruptBagError, KeyError):
            pass
    writer.close()
    return n_chunks, used


# --- bag info --------------------------------------------------------------------------------


def _format_size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _format_time(ns: int) -> str:
    dt = datetime.fromtimestamp(ns // 1_000_000_000, tz=timezone.utc)
    return (f"{dt.strftime('%b %d %Y %H:%M:%S')}.{ns % 1_000_000_000:09d} "
            f"({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})")


def info(path: str | os.PathLike) -> str:
    """A text summary of a bag in the layout of ``ros2 bag info``, plus the stored
    parameters and the QoS of each topic."""
    with BagReader(path) as reader:
        lines = []
        label = lambda name: f"{name + ':':<19}"  # noqa: E731 - ros2 bag info's column
        lines.append(label("Files") + ("\n" + " " * 19).join(str(p.name) for p in reader.files))
        lines.append(label("Bag size") + _format_size(reader.size))
        lines.append(label("Storage id") + "mcap")
        lines.append(label("ROS Distro") + (reader.ros_distro or "unknown"))
        lines.append(label("Duration") + f"{reader.duration / 1e9:.9f}s")
        if reader.message_count:
            lines.append(label("Start") + _format_time(reader.start_time))
            lines.append(label("End") + _format_time(reader.end_time))
        lines.append(label("Messages") + str(reader.message_count))
        topics = sorted(reader.topics.values(), key=lambda t: t.name)
        width = max((len(t.name) for t in topics), default=0)
        rows = [f"Topic: {t.name:<{width}} | Type: {t.type} | Count: {t.message_count} | "
                f"Serialization Format: {t.serialization_format}" for t in topics]
        lines.append(label("Topic information") + ("\n" + " " * 19).join(rows))
        lines.append(label("Service") + "0")
        lines.append(label("Service information"))
        qos_rows = []
        for t in topics:
            if t.offered_qos_profiles:
                q = t.offered_qos_profiles[0]
                more = (f" (+{len(t.offered_qos_profiles) - 1} more publishers)"
                        if len(t.offered_qos_profiles) > 1 else "")
                qos_rows.append(f"{t.name}: {q.reliability}, {q.durability}, history "
                                f"{q.history}/{q.depth}{more}")
        if qos_rows:
            lines.append(label("Offered QoS") + ("\n" + " " * 19).join(qos_rows))
        snaps = reader.parameter_snapshots()
        if snaps:
            latest = reader.parameters()
            rows = []
            for node in sorted(latest):
                count = sum(1 for s in snaps if s.node == node)
                values = ", ".join(f"{k}={json.dumps(v)}" for k, v in sorted(latest[node].items()))
                rows.append(f"{node} ({count} snapshot{'s' if count != 1 else ''}): {values}")
            lines.append(label("Parameters") + ("\n" + " " * 19).join(rows))
        return "\n".join(lines)
