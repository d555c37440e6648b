"""Message classes: by type name, for endpoints of topics known only at run time (a
recorder's, a replay's, the bridge's), and of each loop topic, from
:data:`pam_arm_common.names.TOPIC_TYPES`.
"""

from __future__ import annotations

import functools
import importlib
from typing import Any

from pam_arm_common.names import TOPIC_TYPES

__all__ = ["message_class", "topic_class"]


def message_class(type_name: str) -> Any:
    """The generated Python class of ``pkg/msg/Type`` (also ``pkg/Type``); LookupError when
    the interface package is not installed.
    """
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise LookupError(f"{type_name!r} is not a ROS type name (pkg/msg/Type)")
    package, kind, name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise LookupError(f"type {type_name} is not installed (no Python module "
                          f"{package}.{kind}.{name})") from None


@functools.cache
def topic_class(topic: str) -> Any:
    """The message class of the loop topic ``topic`` (a name of :data:`TOPIC_TYPES`, e.g.
    ``JOINT_STATES``).
    """
    return message_class(TOPIC_TYPES[topic])
