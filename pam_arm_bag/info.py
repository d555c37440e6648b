"""``pam-arm bag info``: a text summary of a bag in the layout of ``ros2 bag info``, plus the
stored parameters and the QoS of each topic. No ROS here.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from datetime import UTC, datetime

from pam_arm_bag.metadata import TopicInfo
from pam_arm_bag.reader import BagReader

__all__ = ["info"]


def _format_size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _format_time(ns: int) -> str:
    dt = datetime.fromtimestamp(ns // 1_000_000_000, tz=UTC)
    return (f"{dt.strftime('%b %d %Y %H:%M:%S')}.{ns % 1_000_000_000:09d} "
            f"({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})")


#: Width of ``ros2 bag info``'s label column.
_COLUMN = 19


def _field(name: str, rows: Iterable[str] | str = "") -> str:
    """``name:`` in the label column, then the rows one under the other."""
    rows = [rows] if isinstance(rows, str) else list(rows)
    return f"{name + ':':<{_COLUMN}}" + ("\n" + " " * _COLUMN).join(rows)


def _topic_rows(topics: list[TopicInfo]) -> list[str]:
    width = max((len(t.name) for t in topics), default=0)
    return [f"Topic: {t.name:<{width}} | Type: {t.type} | Count: {t.message_count} | "
            f"Serialization Format: {t.serialization_format}" for t in topics]


def _qos_rows(topics: list[TopicInfo]) -> list[str]:
    """The first publisher's QoS of each topic that has one."""
    rows = []
    for t in topics:
        if t.offered_qos_profiles:
            q = t.offered_qos_profiles[0]
            more = (f" (+{len(t.offered_qos_profiles) - 1} more publishers)"
                    if len(t.offered_qos_profiles) > 1 else "")
            rows.append(f"{t.name}: {q.reliability}, {q.durability}, history "
                        f"{q.history}/{q.depth}{more}")
    return rows


def _parameter_rows(reader: BagReader) -> list[str]:
    """Each node's latest parameters and how many snapshots it has."""
    snaps = reader.parameter_snapshots()
    latest = reader.parameters()
    rows = []
    for node in sorted(latest):
        count = sum(1 for s in snaps if s.node == node)
        values = ", ".join(f"{k}={json.dumps(v)}" for k, v in sorted(latest[node].items()))
        rows.append(f"{node} ({count} snapshot{'s' if count != 1 else ''}): {values}")
    return rows


def _damage_rows(reader: BagReader, damaged: list) -> list[str]:
    rows = [f"{path.name}: the chunk at byte {d.offset} (log times {d.start / 1e9:.3f}-"
            f"{d.end / 1e9:.3f} s) fails its check: run 'pam-arm bag reindex' to recover the "
            f"others" for path, d in damaged]
    rows += [f"log times {start / 1e9:.3f}-{end / 1e9:.3f} s: a damaged chunk that reindex "
             f"passed over" for start, end in reader.lost_spans()]
    return rows


def info(path: str | os.PathLike, damaged: list | None = None) -> str:
    """A text summary of a bag in the layout of ``ros2 bag info``, plus the stored
    parameters, the QoS of each topic, and what is damaged or lost.

    ``damaged`` is :meth:`BagReader.damaged_chunks`'s answer when the caller has it already
    (None: every chunk is checked here).

    Parameters
    ----------
    path : str or os.PathLike
        The bag folder or a ``.mcap`` file.
    damaged : list, optional
        The bag's damaged chunks, as :meth:`BagReader.damaged_chunks` gives them; None = check
        every chunk here.
    """
    with BagReader(path) as reader:
        damaged = reader.damaged_chunks() if damaged is None else damaged
        lines = [_field("Files", (str(p.name) for p in reader.files)),
                 _field("Bag size", _format_size(reader.size)),
                 _field("Storage id", "mcap"),
                 _field("ROS Distro", reader.ros_distro or "unknown"),
                 _field("Duration", f"{reader.duration / 1e9:.9f}s")]
        if reader.message_count:
            lines.append(_field("Start", _format_time(reader.start_time)))
            lines.append(_field("End", _format_time(reader.end_time)))
        lines.append(_field("Messages", str(reader.message_count)))
        topics = sorted(reader.topics.values(), key=lambda t: t.name)
        lines += [_field("Topic information", _topic_rows(topics)),
                  _field("Service", "0"),
                  _field("Service information")]
        qos_rows = _qos_rows(topics)
        if qos_rows:
            lines.append(_field("Offered QoS", qos_rows))
        damage_rows = _damage_rows(reader, damaged)
        if damage_rows:
            lines.append(_field("Damaged", damage_rows))
        parameter_rows = _parameter_rows(reader)
        if parameter_rows:
            lines.append(_field("Parameters", parameter_rows))
        return "\n".join(lines)
