"""Parameter values as text: what a user types, read as a number where it is one, and a value
written as ``--ros-args -p name:=value`` reads it. No ROS here.

PyYAML reads YAML 1.1, where ``1e308`` and ``1.0e308`` are strings (1.1 wants a dot and a
signed exponent: ``1.0e+308``); rcl's parser, YAML 1.2 and users take them for numbers. Every
place that parses a value users write (``pam-arm ... --set``, ``pam-arm param set``, a
params file the command line reads, a sweep or tune spec) reads it with :func:`parse` or
:func:`load`, so a number is a number wherever it is typed.
"""

from __future__ import annotations

import re
from typing import IO, Any

import yaml

__all__ = ["Loader", "parse", "load", "value_text"]


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads YAML 1.2's floats: an exponent without a sign, a
    mantissa without a dot (``1e308``, ``1.0e308``, ``2E-3``).
    """


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def parse(text: str) -> Any:
    """A value as the user typed it (``3``, ``1e308``, ``sta``, ``[0.1, 0.2]``), as YAML."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 (a SafeLoader)


def load(stream: str | bytes | IO) -> Any:
    """A YAML document (a params file, a spec), numbers read as :func:`parse` reads them."""
    return yaml.load(stream, Loader=Loader)  # noqa: S506 (a SafeLoader)


def value_text(value: Any) -> str:
    """``value`` (a tuple as a list) in YAML flow style, as ``-p name:=value`` and a params
    file take it: ``3.0``, ``sta``, ``[0.02, 0.05]``.
    """
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True).strip()
    return text.removesuffix("...").strip()
