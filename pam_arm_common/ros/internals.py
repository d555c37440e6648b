"""Every use of rclpy's (and rcl's) private internals, in one place: an rclpy upgrade audits
this file alone.

They work because rclpy is pinned (:data:`RCLPY_VERSION`); importing this module checks the
version installed and refuses any other with an ImportError that names it, as the C layouts
below are checked against their sizes. What is here, and who needs it:

* :data:`RCLError`: rcl's error (:func:`pam_arm_common.ros.process.run` says it in one line);
* :class:`UnservedSubscription`: a subscription no executor serves (rclpy's C
  ``Subscription``), polled by :class:`pam_arm_common.ros.clocks.SimClock` and
  :class:`pam_arm_common.ros.sender.SenderSubscription`;
* :class:`SerializedTaker`: ``rcl_take_serialized_message`` through ctypes, which gives the
  publisher's gid that rclpy 7.1.6's message info leaves out (the sender subscription);
* :func:`parameter_overrides`: the start values given with ``-p``, YAML or
  ``parameter_overrides`` (rclpy cannot tell a default from a value given otherwise);
* :func:`destroy_parameter_client`: the service clients of an ``AsyncParameterClient``,
  which has no ``destroy()`` in 7.1.6;
* :func:`take_over_time_source` and :func:`set_ros_time`: the node's ``TimeSource`` without
  its own ``/clock`` subscription, set from outside (``SimClock``);
* :func:`intercept_change_state`, :func:`lifecycle_state`, :func:`lifecycle_transitions` and
  :func:`destroy_state_machine`: a lifecycle node's state machine and ``change_state``
  service (``pam_arm_control.lifecycle``);
* :func:`deliver_message_info`: a subscription switched to "with message info" after it was
  made (the recorder's taps).

The C layouts of the ctypes take, from the Jazzy headers (64-bit):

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
"""

from __future__ import annotations

import ctypes
import os
import re
from collections.abc import Callable
from importlib import metadata
from typing import Any

from rclpy.clock import ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rcl
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rclpy.time import Time
from rclpy.type_support import check_is_valid_msg_type

from pam_arm_common.msgdefs import share_directories

__all__ = ["RCLPY_VERSION", "RCLError", "UnknownROSArgsError", "UnservedSubscription",
           "SerializedTaker",
           "parameter_overrides", "destroy_parameter_client", "take_over_time_source",
           "set_ros_time", "intercept_change_state", "lifecycle_state", "lifecycle_transitions",
           "destroy_state_machine", "deliver_message_info"]

#: The rclpy every use below was read against (Jazzy's, from the pip wheels).
RCLPY_VERSION = "7.1.6"


def installed_rclpy_version() -> str | None:
    """The version of the rclpy installed: the wheel's (``ros-rclpy``), else the ``package.xml``
    of a ROS install; None when neither tells.
    """
    try:
        return metadata.version("ros-rclpy")
    except metadata.PackageNotFoundError:
        pass
    for share in share_directories():
        package = share / "rclpy" / "package.xml"
        if package.is_file():
            found = re.search(r"<version>\s*([^<\s]+)\s*</version>", package.read_text())
            if found:
                return found.group(1)
    return None


def check_rclpy_version(found: str | None) -> None:
    """Refuse an rclpy other than :data:`RCLPY_VERSION`: the internals below may have moved."""
    if found != RCLPY_VERSION:
        raise ImportError(
            f"pam_arm_common.ros.internals: rclpy {found or 'of an unknown version'} is "
            f"installed; pam-arm uses rclpy internals read against rclpy {RCLPY_VERSION} "
            f"(install ros-rclpy=={RCLPY_VERSION}, or audit this module for the new one)")


check_rclpy_version(installed_rclpy_version())

#: What rcl's failures raise (e.g. ``rclpy.init`` given a ``--params-file`` that is not
#: YAML): the C extension's own type, which rclpy exports nowhere else.
RCLError = _rcl.RCLError
#: What ``rclpy.init`` raises for arguments after ``--ros-args`` that are not ROS arguments.
UnknownROSArgsError = _rcl.UnknownROSArgsError


# -- subscriptions that no executor serves ---------------------------------------------

class UnservedSubscription:
    """A subscription of ``node`` made as ``Node.create_subscription`` makes one (rclpy's C
    ``Subscription``), but that no executor serves: its owner takes from it when it wants
    (:meth:`take`, or a :class:`SerializedTaker`) and :meth:`destroy` s it before the node,
    which does not know it.
    """

    def __init__(self, node: Node, msg_type, topic: str, qos: QoSProfile) -> None:
        check_is_valid_msg_type(msg_type)  # loads the type support the constructor needs
        with node.handle:
            self._handle = _rcl.Subscription(node.handle, msg_type, topic,
                                             qos.get_c_qos_profile())
        self._msg_type = msg_type
        self.topic_name: str = self._handle.get_topic_name()

    def take(self) -> bytes | None:
        """The next message waiting, serialized; None when none waits."""
        with self._handle:
            taken = self._handle.take_message(self._msg_type, True)
        return taken[0] if taken is not None else None

    def destroy(self) -> None:
        """The subscription goes, once no take holds it."""
        self._handle.destroy_when_not_in_use()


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
        raise ImportError(f"pam_arm_common.ros.internals: {_struct.__name__} is "
                          f"{ctypes.sizeof(_struct)} bytes, the Jazzy header says {_size}")


def _loaded(name: str) -> ctypes.CDLL:
    """The copy of library ``name`` that rclpy has mapped into this process: a second copy
    would have state of its own (its error string, for one).
    """
    with open("/proc/self/maps") as maps:
        for line in maps:
            path = line.split()[-1]
            if os.path.basename(path) == name:
                return ctypes.CDLL(path)
    raise ImportError(f"pam_arm_common.ros.internals: {name} is not loaded (rclpy loads it)")


def _bind(lib: ctypes.CDLL, name: str, restype, *argtypes):
    function = getattr(lib, name)
    function.restype, function.argtypes = restype, list(argtypes)
    return function


_librcl, _rcutils = _loaded("librcl.so"), _loaded("librcutils.so")
_take = _bind(_librcl, "rcl_take_serialized_message", ctypes.c_int, ctypes.c_void_p,
              ctypes.POINTER(_Bytes), ctypes.POINTER(_MessageInfo), ctypes.c_void_p)
_default_allocator = _bind(_rcutils, "rcutils_get_default_allocator", _Allocator)
_zero_bytes = _bind(_rcutils, "rcutils_get_zero_initialized_uint8_array", _Bytes)
_bytes_init = _bind(_rcutils, "rcutils_uint8_array_init", ctypes.c_int, ctypes.POINTER(_Bytes),
                    ctypes.c_size_t, ctypes.POINTER(_Allocator))
_bytes_fini = _bind(_rcutils, "rcutils_uint8_array_fini", ctypes.c_int, ctypes.POINTER(_Bytes))
_error_string = _bind(_rcutils, "rcutils_get_error_string", _ErrorString)
_reset_error = _bind(_rcutils, "rcutils_reset_error", None)


class SerializedTaker:
    """rcl's take of a serialized message, with its message info, from ``subscription``, into
    one buffer reused for every message: take from one thread only, never after the
    subscription is destroyed, and :meth:`close` it then.
    """

    def __init__(self, subscription: UnservedSubscription) -> None:
        self._handle, self._topic = subscription._handle, subscription.topic_name
        self._buffer = _zero_bytes()
        allocator = _default_allocator()
        if _bytes_init(ctypes.byref(self._buffer), 64, ctypes.byref(allocator)) != _OK:
            raise MemoryError(f"no buffer for the messages of {self._topic}")
        self._info = _MessageInfo()

    def take(self) -> tuple[bytes, bytes] | None:
        """The next message waiting (serialized) and its publisher's gid (16 bytes, as
        ``TopicEndpointInfo.endpoint_gid``), or None when none waits.
        """
        with self._handle:  # keeps a destroy waiting until the take is done
            ret = _take(self._handle.pointer, ctypes.byref(self._buffer),
                        ctypes.byref(self._info), None)
        if ret == _NOTHING:
            return None
        if ret != _OK:
            text = _error_string().str.decode(errors="replace")
            _reset_error()
            raise RuntimeError(f"taking a message of {self._topic} failed ({ret}): {text}")
        return (ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length),
                bytes(self._info.publisher_gid.data))

    def close(self) -> None:
        """The buffer goes."""
        _bytes_fini(ctypes.byref(self._buffer))


# -- parameters --------------------------------------------------------------------------

def parameter_overrides(node: Node) -> dict[str, Any]:
    """The start values given to ``node`` (``-p``, YAML, ``parameter_overrides``): name →
    ``Parameter``. The node's own dict (kept by rclpy since Foxy): a value changed in it is
    the one ``declare_parameter`` then finds.
    """
    return getattr(node, "_parameter_overrides", {})


def destroy_parameter_client(node: Node, client) -> None:
    """Destroy an ``AsyncParameterClient``'s service clients: rclpy 7.1.6's has no destroy(),
    and its six clients are the node's, so each client made for a node that came and went
    would stay behind.
    """
    for name in ("_get_parameter_client", "_list_parameter_client", "_set_parameter_client",
                 "_get_parameter_types_client", "_describe_parameters_client",
                 "_set_parameters_atomically_client"):
        service = getattr(client, name, None)
        if service is not None:
            node.destroy_client(service)


# -- the time source ---------------------------------------------------------------------

def take_over_time_source(node: Node):
    """``node``'s ``TimeSource``, its ``/clock`` subscription gone: it never makes another
    one when ``use_sim_time`` is switched on again (it still switches the clocks between the
    times), and :func:`set_ros_time` sets it from outside.
    """
    source = node._time_source
    source._subscribe_to_clock_topic = lambda: None
    if source._clock_sub is not None:
        node.destroy_subscription(source._clock_sub)
        source._clock_sub = None
    return source


def set_ros_time(source, t_ns: int) -> None:
    """Set the clocks of ``source`` to sim time ``t_ns`` [ns], as its own ``/clock`` callback
    would (their jump callbacks run).
    """
    time = source._last_time_set = Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME)
    for clock in source._associated_clocks:
        clock.set_ros_time_override(time)


# -- lifecycle nodes ---------------------------------------------------------------------

def intercept_change_state(node, handler: Callable) -> Callable:
    """Make ``handler(request, response)`` the callback of the lifecycle node's
    ``change_state`` service; returns rclpy's own callback, for ``handler`` to call.
    """
    service = node._service_change_state
    original, service.callback = service.callback, handler
    return original


def lifecycle_state(node) -> str:
    """The label of the lifecycle node's current state."""
    return node._state_machine.current_state[1]


def lifecycle_transitions(node) -> list[tuple[int, str]]:
    """(id, label) of the transitions valid from the lifecycle node's current state."""
    return [(t[0], t[1]) for t in node._state_machine.available_transitions]


def destroy_state_machine(node) -> None:
    """Destroy a lifecycle node's state machine (a plain node has none): rclpy 7.1.6 leaves
    it, and it holds the node, which collected later would unregister the ``/rosout``
    publisher of the next node of its name.
    """
    machine = getattr(node, "_state_machine", None)
    if machine is not None:
        machine.destroy_when_not_in_use()


# -- message info ------------------------------------------------------------------------

def deliver_message_info(subscription: Subscription) -> None:
    """Hand ``subscription``'s callback the message info too, though it was made with a
    callback of one argument (rclpy chooses from the callback's signature).
    """
    subscription._callback_type = Subscription.CallbackType.WithMessageInfo
