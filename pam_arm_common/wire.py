"""Serialized messages on the 1 kHz path without building Python message objects.

rclpy turns every message into Python objects and back: ~5-15 µs a message, a large share of
a lockstep step. The loop's messages have fixed layouts (one joint, a known name), so a
:class:`Template` serializes an example once with rclpy's own serializer, finds where each
value sits, and from then on writes values into a copy of those bytes, or reads them out of
received bytes that have the same layout. Bytes of any other layout (another joint name, more
joints, a longer frame_id) are not for the fast path: :meth:`Template.read` returns None and
the caller deserializes them the ordinary way. The bytes are exactly rclpy's, so nothing on
the wire changes.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from rclpy.serialization import deserialize_message, serialize_message

__all__ = ["wire_bytes", "canonical_bytes", "padding", "joint_state", "clock", "reference",
           "float64", "float64_array"]

_FORMATS = {"d": 8, "i": 4, "I": 4}


def wire_bytes(message: Any) -> bytes:
    """The bytes an ordinary rclpy publisher puts on the wire for ``message``.

    ``serialize_message`` pads the CDR payload to a multiple of 8 bytes, with whatever the
    buffer held; a publisher sends it padded to 4. A JointTrajectory of one point comes out as
    100 bytes where 96 go on the wire, and a reader such as rosbags refuses more than 3
    bytes of trailing padding. The 4 bytes are padding exactly when the message still
    deserializes, equal, without them.
    """
    data = serialize_message(message)
    if len(data) > 8 and len(data) % 8 == 4:  # 4-byte header + a payload padded to 8
        shorter = data[:-4]
        try:
            if deserialize_message(shorter, type(message)) == message:
                return shorter
        except Exception:  # noqa: BLE001  (rclpy raises RMWError: the 4 bytes were data)
            pass
    return data


#: CDR sizes (= alignments) of the primitive types the loop's messages hold.
_PRIMITIVES = {"boolean": 1, "octet": 1, "uint8": 1, "int8": 1, "int16": 2, "uint16": 2,
               "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8, "double": 8}


def padding(message: Any) -> list[int]:
    """The offsets of the alignment padding in ``message``'s CDR bytes (plain CDR, little
    endian, alignment counted from the end of the 4-byte encapsulation header).
    """
    found: list[int] = []
    pos = 4

    def align(n: int) -> None:
        nonlocal pos
        while (pos - 4) % n:
            found.append(pos)
            pos += 1

    def walk(value: Any, kind: str) -> None:
        nonlocal pos
        if kind in _PRIMITIVES:
            align(_PRIMITIVES[kind])
            pos += _PRIMITIVES[kind]
        elif kind == "string":
            align(4)
            pos += 4 + len(value.encode()) + 1
        elif kind.startswith("sequence<"):
            align(4)
            pos += 4
            for item in value:
                walk(item, kind[len("sequence<"):-1])
        else:
            for name, field_kind in value.get_fields_and_field_types().items():
                walk(getattr(value, name), field_kind)

    walk(message, "")
    return found + list(range(pos, pos + (-(pos - 4)) % 4))  # and the tail's


def canonical_bytes(message: Any) -> bytes:
    """:func:`wire_bytes` with the padding set to 0: the serializer leaves padding as whatever
    its buffer held, so the same message would go out, and be recorded, with different bytes
    from one process to the next. What a :class:`Template` writes.
    """
    data = bytearray(wire_bytes(message))
    for i in padding(message):
        if i < len(data):
            data[i] = 0
    if deserialize_message(bytes(data), type(message)) != message:
        raise ValueError(f"{type(message).__name__}: the computed padding holds data")
    return bytes(data)


class Template:
    """The serialized layout of one example message, with named value slots.

    Parameters
    ----------
    example : message
        A message with the layout to reuse (its values are irrelevant).
    slots : dict
        name → (setter, format): ``setter(msg, value)`` puts a value into the example, and
        format is a struct code (``d`` float64, ``i`` int32, ``I`` uint32).
    """

    def __init__(self, example: Any,
                 slots: dict[str, tuple[Callable[[Any, Any], None], str]]) -> None:
        self.names = tuple(slots)
        offsets = []
        for i, (name, (_setter, fmt)) in enumerate(slots.items()):
            offsets.append((name, fmt, self._locate(example, slots, name, i)))
        self._bytes = canonical_bytes(example)
        self._buffer = bytearray(self._bytes)
        self._packers = [(struct.Struct("<" + fmt), off) for _, fmt, off in offsets]
        free = set(padding(example))
        for _, fmt, off in offsets:
            free.update(range(off, off + _FORMATS[fmt]))
        # Every byte that is neither a value nor padding must match for a received message to
        # take the fast path (a sender's padding holds whatever its memory held).
        self._fixed = []
        start = None
        for i in range(len(self._bytes) + 1):
            if i < len(self._bytes) and i not in free:
                start = i if start is None else start
            elif start is not None:
                self._fixed.append((start, i, self._bytes[start:i]))
                start = None
        self.size = len(self._bytes)
        # read() in two C calls: the fixed bytes as one tuple of strings, the slots as one
        # tuple of values (``x`` skips what lies between), instead of a slice or an unpack
        # for each (5 µs a read of a JointState before, on the 1 kHz path of every node).
        self._check = struct.Struct("<" + "".join(
            f"{lo - (self._fixed[k - 1][1] if k else 0)}x{hi - lo}s"
            for k, (lo, hi, _) in enumerate(self._fixed)))
        self._expected = tuple(fixed for _, _, fixed in self._fixed)
        by_offset = sorted(range(len(offsets)), key=lambda k: offsets[k][2])
        layout, end = "<", 0
        for k in by_offset:
            _, fmt, off = offsets[k]
            layout += f"{off - end}x{fmt}"
            end = off + _FORMATS[fmt]
        self._values = struct.Struct(layout)
        # Where each slot, in the order given, is among the values in the order of the bytes.
        order = tuple(by_offset.index(k) for k in range(len(offsets)))
        self._order = None if order == tuple(range(len(offsets))) else order

    @staticmethod
    def _locate(example, slots, name, i) -> int:
        """The offset of slot ``name``: serialize with two distinct markers in it."""
        setter, fmt = slots[name]
        found = []
        for marker in (_marker(fmt, i, 0), _marker(fmt, i, 1)):
            setter(example, marker)
            data = serialize_message(example)
            pattern = struct.pack("<" + fmt, marker)
            at = data.find(pattern)
            if at < 0 or data.find(pattern, at + 1) >= 0:
                raise ValueError(f"slot {name}: marker not found exactly once")
            found.append(at)
        setter(example, _marker(fmt, i, 2))
        if found[0] != found[1]:
            raise ValueError(f"slot {name}: the layout moves with the value")
        return found[0]

    def write(self, *values) -> bytes:
        """Serialized bytes with ``values`` in the slots, in the order they were given."""
        buf = self._buffer
        for (packer, off), value in zip(self._packers, values):
            packer.pack_into(buf, off, value)
        return bytes(buf)

    def read(self, data: bytes) -> tuple | None:
        """The slot values of ``data`` if it has this layout, else None."""
        if len(data) != self.size or self._check.unpack_from(data) != self._expected:
            return None
        values = self._values.unpack_from(data)
        return values if self._order is None else tuple(values[k] for k in self._order)


def _marker(fmt: str, slot: int, variant: int):
    """A value unlikely to occur anywhere else in a small message."""
    k = 3 * slot + variant + 1  # distinct for every slot and variant (0, 1, 2)
    if fmt == "d":
        return 1.2345678901234567e-200 * k
    return (0x5A3C0000 if fmt == "I" else 0x1A3C0000) + k


# -- the loop's messages -----------------------------------------------------------------

def _stamp(attr: str):
    """Setter of the header stamp's ``sec`` or ``nanosec``."""
    return lambda m, v: setattr(m.header.stamp, attr, v)


def _item(field: str, index: int = 0):
    """Setter of element ``index`` of the array ``field`` (dotted path from the message)."""
    def set_(m, v):
        obj = m
        *path, last = field.split(".")
        for part in path:
            obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
        getattr(obj, last)[index] = v
    return set_


def joint_state(joint: str) -> Template:
    """sensor_msgs/JointState of one joint: slots sec, nanosec, position, velocity, effort."""
    from sensor_msgs.msg import JointState

    msg = JointState(name=[joint], position=[0.0], velocity=[0.0], effort=[0.0])
    return Template(msg, {"sec": (_stamp("sec"), "i"), "nanosec": (_stamp("nanosec"), "I"),
                          "position": (_item("position"), "d"),
                          "velocity": (_item("velocity"), "d"), "effort": (_item("effort"), "d")})


def clock() -> Template:
    """rosgraph_msgs/Clock: slots sec, nanosec."""
    from rosgraph_msgs.msg import Clock

    return Template(Clock(), {"sec": (lambda m, v: setattr(m.clock, "sec", v), "i"),
                              "nanosec": (lambda m, v: setattr(m.clock, "nanosec", v), "I")})


def reference(joint: str) -> Template:
    """trajectory_msgs/JointTrajectory of one joint and one point: slots sec, nanosec, and the
    point's position, velocity, acceleration.
    """
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    point = JointTrajectoryPoint(positions=[0.0], velocities=[0.0], accelerations=[0.0],
                                 time_from_start=Duration())
    msg = JointTrajectory(joint_names=[joint], points=[point])
    return Template(msg, {"sec": (_stamp("sec"), "i"), "nanosec": (_stamp("nanosec"), "I"),
                          "position": (_item("points.0.positions"), "d"),
                          "velocity": (_item("points.0.velocities"), "d"),
                          "acceleration": (_item("points.0.accelerations"), "d")})


def float64() -> Template:
    """std_msgs/Float64: slot data."""
    from std_msgs.msg import Float64

    return Template(Float64(), {"data": (lambda m, v: setattr(m, "data", v), "d")})


def float64_array(labels: tuple[str, ...]) -> Template:
    """std_msgs/Float64MultiArray with one dimension labelled "a,b,c": one slot per label."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    n = len(labels)
    msg = Float64MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(
        label=",".join(labels), size=n, stride=n)]), data=[0.0] * n)
    return Template(msg, {name: (_item("data", i), "d") for i, name in enumerate(labels)})
