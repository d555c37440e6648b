"""A node's parameters declared from a config dataclass of :mod:`pam_arm_common.schema`: the
schema → ROS parameters bridge (descriptors, start values, validation and application of
changes at run time), and ``use_sim_time`` on by default.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from pam_arm_common.ros.internals import destroy_state_machine, parameter_overrides
from pam_arm_common.ros.process import StartupError
from pam_arm_common.schema import Spec, from_parameters, specs

__all__ = ["ConfigParameters", "use_sim_time_by_default"]


def use_sim_time_by_default(node: Node) -> None:
    """Make ``use_sim_time`` default to true (the plant owns the clock), unless the user set it.

    rclpy has no public way to tell a default from a value given with ``-p``, YAML or
    ``parameter_overrides``: :func:`~pam_arm_common.ros.internals.parameter_overrides`.
    """
    if "use_sim_time" not in parameter_overrides(node):
        node.set_parameters([Parameter("use_sim_time", value=True)])


#: Spec.kind → the ROS parameter type.
_ROS_TYPES = {
    "bool": ParameterType.PARAMETER_BOOL, "integer": ParameterType.PARAMETER_INTEGER,
    "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING,
    "double[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "integer[]": ParameterType.PARAMETER_INTEGER_ARRAY,
    "string[]": ParameterType.PARAMETER_STRING_ARRAY,
}


def _descriptor(spec: Spec) -> ParameterDescriptor:
    kind = _ROS_TYPES[spec.kind]
    descriptor = ParameterDescriptor(name=spec.name, type=kind, description=spec.description,
                                     read_only=spec.read_only,
                                     additional_constraints=spec.constraints)
    if kind == ParameterType.PARAMETER_DOUBLE and spec.low is not None and spec.high is not None:
        # Inclusive in ROS; an open end is said in the constraints and refused by the schema.
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=spec.low, to_value=spec.high, step=0.0)]
    return descriptor


def _as_declared(parameter: Parameter, spec: Spec | None) -> Parameter:
    """An integer (array) given for a double (array) parameter, as a double: users type
    ``csmc.gain:=2``, and rclpy would refuse it as the wrong type.
    """
    if spec is None:
        return parameter
    if spec.kind == "double" and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if spec.kind == "double[]" and parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


def _python_value(value: Any) -> Any:
    """ROS parameter value → the config's Python value (arrays become tuples; an array
    declared empty and never set is not set: None).
    """
    if value is None:
        return ()
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return tuple(value)
    return value


class ConfigParameters:
    """A node's parameters declared from a config dataclass (``pam_arm_common.schema``).

    Declares each field with its descriptor (type, description, range, read-only), builds the
    config from the values given at start-up (YAML, ``-p``) and keeps it in step with changes
    at run time: a change is validated against the whole config in the on-set callback (a bad
    value is refused with the config's reason and the old value kept), and applied in the
    post-set callback by calling ``on_change(config, names_changed)``. Integers given for
    double parameters are taken as doubles, as users type ``csmc.gain:=2``.
    """

    def __init__(self, node: Node, config_cls: type,
                 on_change: Callable[[Any, set], None] | None = None) -> None:
        self._node = node
        self._cls = config_cls
        self._specs = {s.name: s for s in specs(config_cls)}
        self._on_change = on_change
        try:
            self.config = self._declare()
        except StartupError:
            # The node never comes to be: leave no half-made one behind. Its rosout publisher
            # is registered by name, and a stray node of that name, whenever it is finally
            # collected, unregisters it for the next node so named (its logs then reach no
            # /rosout). The base class's destroy: the subclass's fields are not made yet.
            Node.destroy_node(node)
            destroy_state_machine(node)  # a lifecycle node's holds it too
            raise
        unknown = sorted(n for n in parameter_overrides(node)
                         if not node.has_parameter(n) and not n.startswith("qos_overrides."))
        if unknown:
            # rclpy drops values for undeclared names silently: a misspelt gain would run
            # with its default unnoticed.
            node.get_logger().warn(f"ignored unknown parameter(s) {', '.join(unknown)}; this "
                                   f"node has {', '.join(self._specs)}")
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _declare(self):
        node = self._node
        overrides = parameter_overrides(node)  # changed in place: what declare_parameter finds
        for name, value in overrides.items():
            overrides[name] = _as_declared(value, self._specs.get(name))
        for spec in self._specs.values():
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            if default == []:  # rclpy cannot tell the type of an empty list: say it
                default = Parameter.Type(_ROS_TYPES[spec.kind])
            try:
                node.declare_parameter(spec.name, default, _descriptor(spec))
            except Exception as exc:  # rclpy raises several types; all mean a bad start value
                raise StartupError(f"{node.get_name()}: parameter {spec.name}: "
                                   f"{_reason(exc, spec)}") from None
        try:
            return from_parameters(self._cls, self._values(self._specs))
        except ValueError as exc:
            raise StartupError(f"{node.get_name()}: parameter {exc}") from None

    def _values(self, names: Iterable[str]) -> dict:
        return {n: _python_value(self._node.get_parameter_or(n).value) for n in names}

    def _coerce(self, parameters: list[Parameter]) -> list[Parameter]:
        return [_as_declared(p, self._specs.get(p.name)) for p in parameters]

    def _candidate(self, parameters: list[Parameter]):
        changes = {p.name: _python_value(p.value) for p in parameters if p.name in self._specs}
        return from_parameters(self._cls, changes, self.config), set(changes)

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            self._candidate(parameters)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        config, names = self._candidate(parameters)
        if not names:
            return
        self.config = config
        if self._on_change is not None:
            self._on_change(config, names)


def _reason(exc: Exception, spec: Spec) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if "type" in type(exc).__name__.lower() or "type" in text.lower():
        kind = {"double": "a double", "double[]": "a list of doubles", "string": "a string",
                "string[]": "a list of strings", "integer": "an integer"}.get(spec.kind, "")
        return f"wrong type: expected {kind}" if kind else text
    return text
