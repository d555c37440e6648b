"""``--help`` of a node's console script, answered before ROS starts, and the argument
parser of the commands that have options of their own. No ROS here.

``pam-arm-sim --help`` must not start a plant, nor ``pam-arm-record --help`` a bag, nor
``pam-arm-bridge --help`` a server: a node's ``main`` asks :func:`answer_help` first, which
prints the usage and the parameters of the node's config schema (type, default, range) and
says whether the process is done. :class:`Parser` is argparse's, but a mistake is one
``error:`` line with exit code 2, as the nodes say theirs.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Iterable

from pam_arm_common.schema import Spec, specs

__all__ = ["help_requested", "usage", "answer_help", "Parser"]

HELP = ("-h", "--help")


def help_requested(args: Iterable[str] | None = None) -> bool:
    """Whether ``-h`` or ``--help`` is among the arguments before ``--ros-args`` (those
    after it are ROS's: a remapped name could be anything).
    """
    args = list(sys.argv[1:] if args is None else args)
    if "--ros-args" in args:
        args = args[:args.index("--ros-args")]
    return any(a in HELP for a in args)


def _default(spec: Spec) -> str:
    value = list(spec.default) if isinstance(spec.default, tuple) else spec.default
    return repr(value) if isinstance(value, str) else str(value)


def _parameter_lines(spec: Spec) -> list[str]:
    rules = spec.constraints
    head = f"  {spec.name} ({spec.kind}, default {_default(spec)}"
    head += (f"; {rules}" if rules else "") + ("; read-only" if spec.read_only else "") + ")"
    return [head, textwrap.fill(spec.description, 100, initial_indent=" " * 6,
                                subsequent_indent=" " * 6)]


def usage(program: str, description: str, config_cls: type | None = None) -> str:
    """The help text of ``program``: how to call it, ``description``, and each parameter of
    ``config_cls`` (none for a node whose description lists them).
    """
    lines = [f"usage: {program} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] "
             "[-r FROM:=TO ...]]", "", description.strip()]
    if config_cls is not None:
        lines += ["", "parameters (-p NAME:=VALUE, or a --params-file):"]
        for spec in specs(config_cls):
            lines += _parameter_lines(spec)
    return "\n".join(lines)


def answer_help(program: str, description: str, config_cls: type | None = None,
                args: Iterable[str] | None = None) -> bool:
    """Print :func:`usage` and return True when ``args`` (default ``sys.argv[1:]``) ask for
    help: the caller then returns 0 without starting anything.
    """
    if not help_requested(args):
        return False
    print(usage(program, description, config_cls))
    return True


class Parser(argparse.ArgumentParser):
    """argparse's parser, but a mistake is one ``error:`` line, exit code 2, and no usage
    block (``--help`` shows it).
    """

    def error(self, message: str):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")
