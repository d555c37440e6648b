"""Node parameters in a bag: a pam-arm extension that other tools skip. No ROS here.

Each snapshot of one node's parameters is an MCAP metadata record named ``ros_parameters``
(:data:`PARAMETERS_RECORD`) with the keys ``node`` (the node's fully qualified name),
``log_time`` (ns, on the bag's log-time axis), ``reason`` (why it was taken, e.g. ``start`` or
``parameter_event``) and one key ``param:<name>`` per parameter whose value is the parameter
value in JSON (``0.001``, ``"lockstep"``, ``[0.02, 0.05]``, ``true``). A snapshot holds the
node's full parameter set at that time; the latest snapshot of a node is its state at the end
of the run. ``mcap info`` and Foxglove's metadata panel show them as they are.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["PARAMETERS_RECORD", "ParameterSnapshot", "parameters_record",
           "snapshot_from_record"]

#: Name of the MCAP metadata records holding node parameter snapshots.
PARAMETERS_RECORD = "ros_parameters"
_PARAM = "param:"


@dataclass(frozen=True)
class ParameterSnapshot:
    """All parameters of one node at one time (``log_time`` [ns] on the bag's log axis)."""

    node: str
    log_time: int
    reason: str
    values: dict


def parameters_record(node: str, values: Mapping[str, Any], log_time: int,
                      reason: str = "") -> dict[str, str]:
    """The record's keys and values for a snapshot of all of ``node``'s parameters (values
    JSON-encodable: bool, int, float, str, lists of those, bytes) taken at ``log_time``.
    """
    record = {"node": node, "log_time": str(int(log_time)), "reason": reason}
    for name, value in values.items():
        value = list(value) if isinstance(value, (bytes, bytearray, tuple)) else value
        if hasattr(value, "tolist"):  # array.array, numpy
            value = value.tolist()
        record[_PARAM + name] = json.dumps(value)
    return record


def snapshot_from_record(record: Mapping[str, str]) -> ParameterSnapshot:
    """The snapshot a record holds; a value that is not JSON is kept as its text, a missing or
    unreadable ``log_time`` is 0.
    """
    params = {}
    for key, text in record.items():
        if key.startswith(_PARAM):
            try:
                params[key[len(_PARAM):]] = json.loads(text)
            except ValueError:
                params[key[len(_PARAM):]] = text
    try:
        stamp = int(record.get("log_time", "0"))
    except ValueError:
        stamp = 0
    return ParameterSnapshot(record.get("node", ""), stamp, record.get("reason", ""), params)
