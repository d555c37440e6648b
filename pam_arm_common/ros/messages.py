"""Message classes by type name, for endpoints of topics known only at run time (a recorder's,
a replay's, the bridge's)."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["message_class"]


def message_class(type_name: str) -> Any:
    """The generated Python class of ``pkg/msg/Type`` (also ``pkg/Type``); LookupError when
    the interface package is not installed."""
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
