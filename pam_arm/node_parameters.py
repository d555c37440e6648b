"""Node parameters as the command line gives them: ``--set NODE:NAME=VALUE`` pairs, a params
file's sections and a namespace, checked against the nodes of the graph before anything runs.

A mistake here is the user's: :class:`UsageError`, which ``pam-arm`` prints as one ``error:``
line with exit code 2. A misspelt node or parameter is refused with the names closest to it,
never silently dropped (rclpy drops overrides of names a node does not declare).
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable
from pathlib import Path

import yaml

from pam_arm_common.param_text import load, parse

__all__ = ["UsageError", "node_values", "check_nodes", "check_names", "check_namespace",
           "warn_unknown_sections", "closest"]


class UsageError(Exception):
    """A mistake in what was typed; ``str()`` is the one line to print after ``error:``."""


def closest(name: str, known: Iterable[str]) -> str:
    """``name``'s nearest matches among ``known`` in words, or all of ``known``."""
    known = list(known)
    near = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
    return f"did you mean {', '.join(near)}?" if near else f"known are {', '.join(known)}"


def node_values(pairs: Iterable[str]) -> dict[str, dict]:
    """``NODE:NAME=VALUE`` strings → {node: {name: value}}, values read as YAML numbers,
    strings and lists are typed (:func:`pam_arm_common.param_text.parse`).
    """
    out: dict[str, dict] = {}
    for pair in pairs:
        node, sep, rest = pair.partition(":")
        name, eq, value = rest.partition("=")
        if not (sep and eq and node and name):
            raise UsageError(f"--set {pair!r}: write NODE:NAME=VALUE, "
                             "e.g. pam_arm_controller:sta.gain=3.0")
        try:
            out.setdefault(node, {})[name] = parse(value)
        except yaml.YAMLError as exc:
            raise UsageError(f"--set {pair!r}: the value is not YAML "
                             f"({' '.join(str(exc).split())})") from None
    return out


def check_nodes(parameters: dict[str, dict], nodes: Iterable[str], hint: str = "") -> None:
    """UsageError unless every node of ``parameters`` is one of ``nodes``."""
    nodes = list(nodes)
    for node in parameters:
        if node not in nodes:
            raise UsageError(f"--set {node}:...: no node {node} in this graph; "
                             f"{closest(node, nodes)}{hint}")


def check_names(parameters: dict[str, dict], configs: dict[str, type]) -> None:
    """UsageError unless each parameter of a node in ``configs`` (node → config class) is
    one its schema declares (``use_sim_time``, every node's, too) and its value keeps the
    rules of that parameter alone (the rules between parameters are the node's to check:
    a params file may give the others).
    """
    from pam_arm_common.schema import specs

    for node, values in parameters.items():
        if node not in configs:
            continue
        declared = {s.name: s for s in specs(configs[node])}
        known = [*declared, "use_sim_time"]
        for name, value in values.items():
            if name not in known:
                raise UsageError(f"--set {node}:{name}: {node} has no parameter {name}; "
                                 f"{closest(name, known)}")
            try:
                if name in declared:
                    declared[name].validate(value)
            except ValueError as exc:
                raise UsageError(f"{node}: {exc}") from None


def check_namespace(namespace: str | None) -> None:
    """UsageError unless ``namespace`` is a valid absolute ROS namespace, e.g. ``/arm2``."""
    if namespace is None:
        return
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace

    try:
        validate_namespace(namespace)
    except InvalidNamespaceException as exc:
        rule = str(exc).splitlines()[0].removeprefix("Invalid namespace: ").rstrip(":")
        raise UsageError(f"--namespace {namespace!r}: {rule} (e.g. /arm2)") from None


def _sections(path: Path) -> dict:
    try:
        document = load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise UsageError(f"--params-file {path}: cannot be read "
                         f"({' '.join(str(exc).split())})") from None
    if not isinstance(document, dict):
        raise UsageError(f"--params-file {path}: must map node names to their "
                         "ros__parameters")
    return document


def warn_unknown_sections(path: Path | None, nodes: Iterable[str]) -> None:
    """Warn (stderr) about each section of the params file ``path`` that names no node of
    ``nodes`` (wildcard sections such as ``/**`` match any); UsageError for a file that
    cannot be read.
    """
    if path is None:
        return
    nodes = list(nodes)
    for section in _sections(path):
        name = str(section).rstrip("/").rpartition("/")[2]
        if "*" in str(section) or name in nodes:
            continue
        print(f"warning: --params-file {path}: section {section!r} is for no node of this "
              f"graph ({', '.join(nodes)}); its parameters are not used", file=sys.stderr)
