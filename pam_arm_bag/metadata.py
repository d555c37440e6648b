"""rosbag2's bag metadata: QoS profiles, ``metadata.yaml`` (version 9) and the YAML layout.

rosbag2 writes its metadata with yaml-cpp: ``metadata.yaml`` beside the ``.mcap`` files, the
same text in the MCAP metadata record ``rosbag2``, and each topic's offered QoS profiles in its
channel's metadata (``offered_qos_profiles``). ``ros2 bag info`` and the ``rosbags`` library
read these texts; the ``rosbags`` reader pairs a ``metadata.yaml`` topic with its MCAP channel
by comparing them, so they are emitted here exactly as yaml-cpp lays them out. No ROS and no
MCAP here: :mod:`pam_arm_bag.writer`, :mod:`pam_arm_bag.reader` and
:mod:`pam_arm_bag.reindex` use these for what they write and read.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from pam_arm_common.qos import INFINITE, Qos

__all__ = ["TopicInfo", "METADATA_VERSION", "ROSBAG2_RECORD", "qos_to_yaml", "qos_from_yaml",
           "emit", "bag_metadata", "write_metadata_yaml", "default_ros_distro"]

#: rosbag2 metadata version written (Jazzy).
METADATA_VERSION = 9
#: The MCAP metadata record holding the serialized bag metadata (rosbag2's name for it).
ROSBAG2_RECORD = "rosbag2"
_INT64_MAX = 2**63 - 1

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


def qos_to_node(qos: Qos) -> dict:
    """The YAML mapping rosbag2 (version 9) writes for one profile."""
    def duration(ns: int) -> dict:
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    return {
        "history": qos.history,
        "depth": qos.depth,
        "reliability": qos.reliability,
        "durability": qos.durability,
        "deadline": duration(qos.deadline),
        "lifespan": duration(qos.lifespan),
        "liveliness": qos.liveliness,
        "liveliness_lease_duration": duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_from_node(node: Mapping) -> Qos:
    """One profile from a mapping in version 9 (names) or version <= 8 (rmw numbers) form."""
    return Qos(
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
    return emit([qos_to_node(q) for q in profiles])


def qos_from_yaml(text: str) -> tuple[Qos, ...]:
    """Parse a channel's ``offered_qos_profiles`` (any metadata version); ValueError
    when it is not YAML.
    """
    if not text:
        return ()
    try:
        nodes = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"offered_qos_profiles is not YAML: {exc}".replace("\n", " ")) from None
    return tuple(qos_from_node(n) for n in nodes or () if isinstance(n, Mapping))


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


# YAML as yaml-cpp emits it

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


def emit(node: Any, indent: int = 0) -> str:
    """Block-style YAML of nested dicts/lists/scalars, laid out like yaml-cpp: 2-space
    indents, ``- `` items, ``[]`` / ``~`` for empty lists / maps, no final newline.
    """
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


def bag_metadata(topics: Sequence[TopicInfo], files: Sequence[tuple[str, int, int, int]],
                 custom_data: Mapping[str, str], ros_distro: str) -> dict:
    """rosbag2's ``BagMetadata`` (version 9) as the nested mapping yaml-cpp encodes.

    ``files``: (path relative to the bag folder, message count, first and last log time [ns])
    of each file; the times of a file without messages are ignored. rosbag2 writes a start of
    INT64_MAX [ns] and a duration of 0 when there is no message.
    """
    used = [f for f in files if f[1]]
    start = min((f[2] for f in used), default=_INT64_MAX)
    duration = max(f[3] for f in used) - start if used else 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f[1] for f in files),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": [qos_to_node(q) for q in t.offered_qos_profiles],
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f[0] for f in files],
        "files": [
            {
                "path": path,
                "starting_time": {"nanoseconds_since_epoch": first if count else _INT64_MAX},
                "duration": {"nanoseconds": last - first if count else 0},
                "message_count": count,
            }
            for path, count, first, last in files
        ],
        "custom_data": dict(custom_data) if custom_data else {},
        "ros_distro": ros_distro,
    }


def default_ros_distro() -> str:
    """The ROS distribution a bag written here names (``ros_distro``)."""
    # The ROS wheels this project pins are Jazzy's; a sourced ROS install sets ROS_DISTRO.
    return os.environ.get("ROS_DISTRO") or "jazzy"


def write_metadata_yaml(folder: Path, node: dict) -> None:
    """``folder/metadata.yaml`` from :func:`bag_metadata`'s mapping, replaced atomically."""
    text = emit({"rosbag2_bagfile_information": node}, 0)
    tmp = folder / "metadata.yaml.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, folder / "metadata.yaml")  # never a half-written metadata.yaml

