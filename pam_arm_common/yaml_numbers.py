"""YAML read with numbers as people write them. No ROS here.

PyYAML follows YAML 1.1, whose floats need a dot and a signed exponent: ``1.0e+308`` is a
float there, but ``1e308``, ``1.0e308`` and ``1e-3`` are strings, so a spec saying
``[0.0, 1e308]`` would be refused with "must be a number". :class:`Loader` also reads the
floats of YAML 1.2's core schema (``[-+]?(\\.[0-9]+|[0-9]+(\\.[0-9]*)?)([eE][-+]?[0-9]+)?``);
everything else reads as :func:`yaml.safe_load` reads it.
"""

from __future__ import annotations

import re

import yaml

__all__ = ["Loader", "load"]

#: YAML 1.2's core float, without its .inf/.nan (YAML 1.1 reads those already).
FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")


class Loader(yaml.SafeLoader):
    """:class:`yaml.SafeLoader` that reads ``1e308`` and ``1.0e308`` as floats."""


# Resolvers are tried in order: YAML 1.1's int and float come first, so "3" stays an int and
# only what YAML 1.1 would leave a string ("1e308") reaches this one.
Loader.add_implicit_resolver("tag:yaml.org,2002:float", FLOAT, list("-+.0123456789"))


def load(text: str):
    """The document in ``text``, as :func:`yaml.safe_load` with :class:`Loader`'s floats."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 (a SafeLoader)
