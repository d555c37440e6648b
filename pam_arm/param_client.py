"""``pam-arm param``: a running node's parameters over the standard ``rcl_interfaces``
services, so it works on any ROS 2 node and interoperates with ``ros2 param``.

The client is a node like the others (:class:`pam_arm.client_node.ClientNode`): it asks,
prints the answer, and finishes with the command's exit code.
"""

from __future__ import annotations

import sys

import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from pam_arm.client_node import ClientNode
from pam_arm_common.ros.process import run

__all__ = ["ParamClientNode", "param_command"]

ACTIONS = ("list", "get", "set", "describe", "dump")

_TYPE_NAMES = {v: k.removeprefix("PARAMETER_").lower()
               for k, v in vars(ParameterType).items() if k.startswith("PARAMETER_")}


def _value_text(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


class ParamClientNode(ClientNode):
    """Runs one ``pam-arm param`` action against node ``remote``, then completes
    ``finished``; ``exit_code`` is then 0, or 1 (not found, refused, no answer)."""

    awaited = "parameter services"

    def __init__(self, action: str, remote: str, name: str | None = None,
                 value: str | None = None, timeout: float = 5.0, **kwargs) -> None:
        super().__init__("param", remote, timeout, **kwargs)
        self._action, self._name, self._value = action, name, value
        self._client = AsyncParameterClient(self, remote)

    def _ready(self) -> bool:
        return self._client.services_are_ready()

    def _ask(self) -> None:
        client, name = self._client, self._name
        if self._action in ("list", "dump"):
            self._then(client.list_parameters([], 0), self._listed)
        elif self._action == "get":
            self._then(client.get_parameters([name]), self._got)
        elif self._action == "describe":
            self._then(client.describe_parameters([name]), self._described)
        else:
            parameter = Parameter(name, value=yaml.safe_load(self._value))
            self._then(client.set_parameters([parameter]),
                       lambda answer: self._was_set(answer, parameter))

    def _listed(self, answer) -> None:
        names = sorted(answer.result.names)
        if self._action == "list":
            return self._finish(0, "\n".join(names))
        self._then(self._client.get_parameters(names), lambda got: self._dumped(names, got))

    def _dumped(self, names: list[str], answer) -> None:
        params = {n: parameter_value_to_python(v) for n, v in zip(names, answer.values)}
        text = yaml.safe_dump({self._remote.lstrip("/"): {"ros__parameters": params}},
                              sort_keys=False)
        self._finish(0, text.rstrip("\n"))

    def _got(self, answer) -> None:
        value = answer.values[0]
        if value.type == ParameterType.PARAMETER_NOT_SET:
            return self._finish(1, f"error: node {self._remote} has no parameter {self._name}")
        self._finish(0, _value_text(parameter_value_to_python(value)))

    def _described(self, answer) -> None:
        d = answer.descriptors[0]
        lines = [f"{self._name}: {_TYPE_NAMES.get(d.type, d.type)}", f"  {d.description}"]
        if d.additional_constraints:
            lines.append(f"  constraints: {d.additional_constraints}")
        lines += [f"  range: [{r.from_value:g}, {r.to_value:g}]" for r in d.floating_point_range]
        if d.read_only:
            lines.append("  read-only")
        self._finish(0, "\n".join(lines))

    def _was_set(self, answer, parameter: Parameter) -> None:
        result = answer.results[0]
        if not result.successful:
            return self._finish(1, f"refused: {result.reason}")
        self._finish(0, f"set {self._name} = {_value_text(parameter.value)}")


def param_command(action: str, remote: str, name: str | None, value: str | None,
                  timeout: float = 5.0) -> int:
    """Run one ``pam-arm param`` action against node ``remote``; returns the exit code."""
    if action in ("get", "describe", "set") and not name:
        print(f"error: param {action} needs a parameter name", file=sys.stderr)
        return 2
    if action == "set" and value is None:
        print("error: param set needs a value", file=sys.stderr)
        return 2
    def build(context):
        return [ParamClientNode(action, remote, name, value, timeout, context=context)]

    return run(build)
