"""A subscription that says who sent each message.

rclpy 7.1.6 gives a subscriber the message and, at most, its timestamps and sequence
numbers: not the publisher's gid, so two publishers of one topic cannot be told apart
message by message. rcl has it: ``rcl_take_serialized_message`` fills an
``rmw_message_info_t`` that holds ``publisher_gid``, the gid the graph shows for that
publisher (``endpoint_gid`` of ``Node.get_publishers_info_by_topic``). :class:`SenderSubscription`
calls it through ctypes, in the very ``librcl`` and ``librcutils`` rclpy has loaded, on a
subscription made as rclpy makes one but that no executor serves (as the polled ``/clock``
of :mod:`pam_arm_common.ros.clocks`): the owner polls :meth:`SenderSubscription.take`.

The C layouts, from the Jazzy headers (64-bit):

* ``rcutils_allocator_t`` (rcutils/allocator.h): four function pointers and ``void *state``,
  40 bytes;
* ``rcutils_uint8_array_t`` (rcutils/types/uint8_array.h), which ``rcl_serialized_message_t``
  is: ``uint8_t *buffer; size_t buffer_length; size_t buffer_capacity;
  rcutils_allocator_t allocator``, 64 bytes;
* ``rmw_gid_t`` (rmw/types.h): ``const char *implementation_identifier;
  uint8_t data[RMW_GID_STORAGE_SIZE = 16]``, 24 bytes;
* ``rmw_message_info_t`` (rmw/types.h): ``int64 source_timestamp; int64 received_timestamp;
  uint64 publication_sequence_number; uint64 reception_sequence_number;
  rmw_gid_t publisher_gid; bool from_intra_process``, 64 bytes.

The sizes are checked when the module is imported: a wrong layout fails there, not in a take.
One subscription has one buffer: take from one thread only.
"""

from __future__ import annotations

import ctypes
import os

from rclpy.node import Node
from rclpy.qos import QoSProfile

from pam_arm_common.ros.internals import unserved_subscription

__all__ = ["SenderSubscription"]

_GID_SIZE = 16  # RMW_GID_STORAGE_SIZE
_OK = 0  # RCL_RET_OK
_NOTHING = 401  # RCL_RET_SUBSCRIPTION_TAKE_FAILED: no message waiting, not an error


class _Allocator(ctypes.Structure):
    _fields_ = [("allocate", ctypes.c_void_p), ("deallocate", ctypes.c_void_p),
                ("reallocate", ctypes.c_void_p), ("zero_allocate", ctypes.c_void_p),
                ("state", ctypes.c_void_p)]


class _Bytes(ctypes.Structure):
    _fields_ = [("buffer", ctypes.POINTER(ctypes.c_uint8)), ("buffer_length", ctypes.c_size_t),
                ("buffer_capacity", ctypes.c_size_t), ("allocator", _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [("implementation_identifier", ctypes.c_char_p),
                ("data", ctypes.c_uint8 * _GID_SIZE)]


class _MessageInfo(ctypes.Structure):
    _fields_ = [("source_timestamp", ctypes.c_int64), ("received_timestamp", ctypes.c_int64),
                ("publication_sequence_number", ctypes.c_uint64),
                ("reception_sequence_number", ctypes.c_uint64),
                ("publisher_gid", _Gid), ("from_intra_process", ctypes.c_bool)]


class _ErrorString(ctypes.Structure):
    _fields_ = [("str", ctypes.c_char * 1024)]  # RCUTILS_ERROR_MESSAGE_MAX_LENGTH


for _struct, _size in ((_Allocator, 40), (_Bytes, 64), (_Gid, 24), (_MessageInfo, 64)):
    if ctypes.sizeof(_struct) != _size:
        raise ImportError(f"pam_arm_common.ros.sender: {_struct.__name__} is "
                          f"{ctypes.sizeof(_struct)} bytes, the Jazzy header says {_size}")


def _loaded(name: str) -> ctypes.CDLL:
    """The copy of library ``name`` that rclpy has mapped into this process: a second copy
    would have state of its own (its error string, for one)."""
    with open("/proc/self/maps") as maps:
        for line in maps:
            path = line.split()[-1]
            if os.path.basename(path) == name:
                return ctypes.CDLL(path)
    raise ImportError(f"pam_arm_common.ros.sender: {name} is not loaded (rclpy loads it)")


def _bind(lib: ctypes.CDLL, name: str, restype, *argtypes):
    function = getattr(lib, name)
    function.restype, function.argtypes = restype, list(argtypes)
    return function


_rcl, _rcutils = _loaded("librcl.so"), _loaded("librcutils.so")
_take = _bind(_rcl, "rcl_take_serialized_message", ctypes.c_int, ctypes.c_void_p,
              ctypes.POINTER(_Bytes), ctypes.POINTER(_MessageInfo), ctypes.c_void_p)
_default_allocator = _bind(_rcutils, "rcutils_get_default_allocator", _Allocator)
_zero_bytes = _bind(_rcutils, "rcutils_get_zero_initialized_uint8_array", _Bytes)
_bytes_init = _bind(_rcutils, "rcutils_uint8_array_init", ctypes.c_int, ctypes.POINTER(_Bytes),
                    ctypes.c_size_t, ctypes.POINTER(_Allocator))
_bytes_fini = _bind(_rcutils, "rcutils_uint8_array_fini", ctypes.c_int, ctypes.POINTER(_Bytes))
_error_string = _bind(_rcutils, "rcutils_get_error_string", _ErrorString)
_reset_error = _bind(_rcutils, "rcutils_reset_error", None)


class SenderSubscription:
    """A subscription of ``topic`` that ``node`` polls: :meth:`take` gives each waiting
    message serialized, with the gid of its publisher. :meth:`destroy` it before the node."""

    def __init__(self, node: Node, msg_type, topic: str, qos: QoSProfile) -> None:
        self._handle = unserved_subscription(node, msg_type, topic, qos)
        self.topic_name: str = self._handle.get_topic_name()
        self._buffer = _zero_bytes()
        allocator = _default_allocator()
        if _bytes_init(ctypes.byref(self._buffer), 64, ctypes.byref(allocator)) != _OK:
            self._handle.destroy_when_not_in_use()
            raise MemoryError(f"no buffer for the messages of {topic}")
        self._info = _MessageInfo()

    def take(self) -> tuple[bytes, bytes] | None:
        """The next message waiting (serialized) and its publisher's gid (16 bytes, as
        ``TopicEndpointInfo.endpoint_gid``), or None when none waits."""
        if self._handle is None:
            raise RuntimeError(f"the subscription of {self.topic_name} was destroyed")
        with self._handle:  # keeps a destroy waiting until the take is done
            ret = _take(self._handle.pointer, ctypes.byref(self._buffer),
                        ctypes.byref(self._info), None)
        if ret == _NOTHING:
            return None
        if ret != _OK:
            text = _error_string().str.decode(errors="replace")
            _reset_error()
            raise RuntimeError(f"taking a message of {self.topic_name} failed ({ret}): {text}")
        return (ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length),
                bytes(self._info.publisher_gid.data))

    def destroy(self) -> None:
        """The subscription and its buffer go; a second call does nothing."""
        if self._handle is None:
            return
        self._handle.destroy_when_not_in_use()
        self._handle = None
        _bytes_fini(ctypes.byref(self._buffer))
