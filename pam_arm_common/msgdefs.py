"""Message definitions and type hashes of installed ROS interfaces, as rosbag2 finds them.

A bag's schema for a type is the text rosbag2 Jazzy's ``LocalMessageDefinitionSource`` builds
from the ament index (the ``.msg`` file and every type it depends on), and its channel carries
the type's ``RIHS01_…`` hash from the installed type description (``.json``). Nothing here
knows about MCAP or ROS client libraries: only files under ``<prefix>/share``.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["message_definition", "type_hash", "share_directories"]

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
    their ``.msg`` files).
    """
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
    r"""``(encoding, text)`` of the schema rosbag2 Jazzy writes for ``type_name``.

    The ``.msg`` text of the type, then each dependency not yet written, depth first in
    sorted order, after ``"\n" + "=" * 80 + "\nMSG: pkg/Type\n"``; types with no ``.msg``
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
    ``share/<pkg>/msg/<Type>.json`` type description, or ``""`` when it is not installed.
    """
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

