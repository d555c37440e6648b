"""``pam-arm param``: a running node's parameters over the standard ``rcl_interfaces``
services, so it works on any ROS 2 node and interoperates with ``ros2 param``.

The client is a node like the others (:class:`pam_arm.client_node.ClientNode`): it asks,
prints the answer, and finishes with the command's exit code: 0 done; 1 the node was not
found or did not answer; 2 a mistake in what was typed (a parameter the node does not have,
a value it refuses), said in one ``error:`` line. A name is looked up among the node's
before it is asked for: the standard services answer an unknown name with an empty list.
"""

from __future__ import annotations

import sys

import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from pam_arm.client_node import ClientNode
from pam_arm.node_parameters import closest
from pam_arm_common.param_text import parse, value_text
from pam_arm_common.ros.process import run

__all__ = ["ParamClientNode", "param_command"]

ACTIONS = ("list", "get", "set", "describe", "dump")

_TYPE_NAMES = {v: k.removeprefix("PARAMETER_").lower()
               for k, v in vars(ParameterType).items() if k.startswith("PARAMETER_")}


class ParamClientNode(ClientNode):
    """Runs one ``pam-arm param`` action against node ``remote``, then completes
    ``finished``; ``exit_code`` is then that of the module docstring.
    """

    awaited = "parameter services"

    def __init__(self, action: str, remote: str, name: str | None = None,
                 value: str | None = None, timeout: float = 5.0, **kwargs) -> None:
        super().__init__("param", remote, timeout, **kwargs)
        self._action, self._name, self._value = action, name, value
        self._client = AsyncParameterClient(self, remote)

    def _ready(self) -> bool:
        return self._client.services_are_ready()

    def _ask(self) -> None:
        self._then(self._client.list_parameters([], 0), self._listed)

    def _named(self, names: list[str]) -> None:
        client, name = self._client, self._name
        if name not in names:
            return self._finish(2, f"error: node {self._remote} has no parameter {name}; "
                                f"{closest(name, names)}")
        if self._action == "get":
            self._then(client.get_parameters([name]), self._got)
        elif self._action == "describe":
            self._then(client.describe_parameters([name]), self._described)
        else:
            parameter = Parameter(name, value=parse(self._value))
            self._then(client.set_parameters([parameter]),
                       lambda answer: self._was_set(answer, parameter))

    def _listed(self, answer) -> None:
        names = sorted(answer.result.names)
        if self._action == "list":
            return self._finish(0, "\n".join(names))
        if self._action != "dump":
            return self._named(names)
        # The service answers a request naming one parameter declared without a value (an
        # empty wait_for) with no values at all: ask for those that have one.
        self._then(self._client.get_parameter_types(names), lambda typed: self._typed(names, typed))

    def _typed(self, names: list[str], answer) -> None:
        names = [n for n, t in zip(names, answer.types) if t != ParameterType.PARAMETER_NOT_SET]
        self._then(self._client.get_parameters(names), lambda got: self._dumped(names, got))

    def _dumped(self, names: list[str], answer) -> None:
        params = {n: parameter_value_to_python(v) for n, v in zip(names, answer.values)}
        text = yaml.safe_dump({self._remote.lstrip("/"): {"ros__parameters": params}},
                              sort_keys=False)
        self._finish(0, text.rstrip("\n"))

    def _got(self, answer) -> None:
        if not answer.values:  # declared without a value (an empty wait_for)
            return self._finish(0, f"{self._name} is not set")
        self._finish(0, value_text(parameter_value_to_python(answer.values[0])))

    def _described(self, answer) -> None:
        (d,) = answer.descriptors
        lines = [f"{self._name}: {_TYPE_NAMES.get(d.type, d.type)}", f"  {d.description}"]
        if d.additional_constraints:
            lines.append(f"  constraints: {d.additional_constraints}")
        lines += [f"  range: [{r.from_value:g}, {r.to_value:g}]" for r in d.floating_point_range]
        if d.read_only:
            lines.append("  read-only")
        self._finish(0, "\n".join(lines))

    def _was_set(self, answer, parameter: Parameter) -> None:
        (result,) = answer.results
        if not result.successful:
            return self._finish(2, f"error: node {self._remote} refused {self._name} = "
                                f"{value_text(parameter.value)}: {result.reason}; the old "
                                "value is kept")
        self._finish(0, f"set {self._name} = {value_text(parameter.value)}")


def param_command(action: str, remote: str, name: str | None, value: str | None,
                  timeout: float = 5.0) -> int:
    """Run one ``pam-arm param`` action against node ``remote``; returns the exit code."""
    if action in ("get", "describe", "set") and not name:
        print(f"error: param {action} needs a parameter name", file=sys.stderr)
        return 2
    if action == "set" and value is None:
        print("error: param set needs a value", file=sys.stderr)
        return 2
    if action == "set":
        try:
            Parameter(name, value=parse(value))
        except (yaml.YAMLError, TypeError) as exc:
            print(f"error: param set {name} {value!r}: not a parameter value "
                  f"({' '.join(str(exc).split())})", file=sys.stderr)
            return 2
    def build(context):
        return [ParamClientNode(action, remote, name, value, timeout, context=context)]

    return run(build)
