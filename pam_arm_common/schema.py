"""A declared parameter schema: frozen config dataclasses whose fields carry their ROS name,
type, default, range and choices, and validate themselves. No ROS here.

Each fact about a parameter is written once, in its :func:`parameter` entry: the node
declares its ROS descriptor from it, the config value checks a value against it, and the
offline simulator and the command line build configs through it. A :class:`Config` keeps only
the rules that tie fields together (:meth:`Config.check`). A bad value raises
:class:`ValueError` ``"name = value: rule"``, so that a node can refuse it with that reason
and keep the old value.

The checks that say so (:func:`refuse`, :func:`require`, :func:`finite`, :func:`integer`) are
the one vocabulary of validation in the project: the sweep and tune specs use them too, with
an ``error`` class of their own.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, NoReturn

__all__ = ["Spec", "Config", "parameter", "wait_for_parameter", "realtime_priority_parameter",
           "specs", "spec",
           "from_parameters", "to_parameters", "refuse", "require", "finite", "integer"]

#: Type names as ROS says them (``ros2 param describe``), by the Python type of a value.
KINDS = {bool: "bool", int: "integer", float: "double", str: "string"}


@dataclass(frozen=True)
class Spec:
    """One config field as a ROS parameter: its name, type, default, range and rules.

    ``low``/``high`` bound a number (or each number of an array), inclusive unless
    ``low_open``/``high_open``; ``choices`` lists the strings allowed; ``rule`` is one more
    test of the whole value, said in words by ``rule_text``; ``item`` is the element type of
    an array whose default is empty.
    """

    name: str  #: ROS parameter name, e.g. ``sta.gain``
    field: str  #: dataclass field name, e.g. ``sta_gain``
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    read_only: bool = False  #: fixed once the node runs
    min_length: int = 0  #: arrays: fewest elements
    item: type | None = None
    rule: Callable[[Any], bool] | None = None
    rule_text: str = ""

    @property
    def element(self) -> type:
        """The Python type of the value, or of an array's elements."""
        if isinstance(self.default, tuple):
            return self.item or type(self.default[0])
        return type(self.default)

    @property
    def kind(self) -> str:
        """The ROS type: ``double``, ``integer``, ``string``, ``bool``, or ``double[]``, ..."""
        return KINDS[self.element] + ("[]" if isinstance(self.default, tuple) else "")

    @property
    def bounds(self) -> str:
        """The range in words, e.g. ``> 0 and <= 0.5`` (empty when unbounded)."""
        return _bounds(self.low, self.low_open, self.high, self.high_open)

    @property
    def constraints(self) -> str:
        """Every rule in words, for the descriptor's ``additional_constraints``."""
        rules = []
        if self.choices:
            rules.append("one of: " + ", ".join(self.choices))
        if self.bounds:
            rules.append(self.bounds)
        if self.min_length:
            rules.append(f"at least {self.min_length} element(s)")
        if self.rule_text:
            rules.append(self.rule_text)
        return "; ".join(rules)

    def validate(self, value: Any) -> Any:
        """``value`` in the field's own type (an int taken for a double, a list for a
        tuple), checked against every rule; ValueError ``"name = value: rule"`` otherwise.
        """
        if isinstance(self.default, tuple):
            require(_is_array(value), self.name, value, "must be a list")
            value = tuple(self._scalar(v) for v in value)
            require(len(value) >= self.min_length, self.name, list(value), "must not be empty")
        else:
            value = self._scalar(value)
        if self.rule is not None:
            shown = list(value) if isinstance(value, tuple) else value  # as a user writes it
            require(self.rule(value), self.name, shown, self.rule_text)
        return value

    def _scalar(self, value: Any) -> Any:
        kind = self.element
        if kind is float:
            return finite(self.name, value, low=self.low, low_open=self.low_open,
                          high=self.high, high_open=self.high_open)
        if kind is int:
            return integer(self.name, value, low=self.low, low_open=self.low_open,
                           high=self.high, high_open=self.high_open)
        require(isinstance(value, kind), self.name, value, f"must be a {KINDS[kind]}")
        if self.choices:
            require(value in self.choices, self.name, value,
                    "must be one of " + ", ".join(self.choices))
        return value


def _is_array(value: Any) -> bool:
    return isinstance(value, (list, tuple)) or type(value).__name__ in ("array", "ndarray")


def _within(value: float, low, low_open: bool, high, high_open: bool) -> bool:
    if low is not None and not (value > low if low_open else value >= low):
        return False
    return high is None or (value < high if high_open else value <= high)


def _bounds(low, low_open: bool, high, high_open: bool) -> str:
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {high:g}")
    return " and ".join(parts)


def parameter(default: Any, description: str, *, name: str | None = None, **rules: Any) -> Any:
    """A dataclass field that is also a ROS parameter (``name`` defaults to the field name).

    ``rules`` are those of :class:`Spec`: ``low``, ``high``, ``low_open``, ``high_open``,
    ``choices``, ``read_only``, ``min_length``, ``item``, ``rule`` and ``rule_text``.

    Parameters
    ----------
    default : Any
        The parameter's default value, checked against ``rules``.
    description : str
        What the parameter is, with its unit: the ROS parameter's description.
    name : str, optional
        The ROS parameter name; None = the field name.
    """
    entry = Spec(name=name or "", field="", default=default, description=description, **rules)
    entry.validate(default)  # a schema whose own default breaks its rules is a bug: fail early
    return dataclasses.field(default=default, metadata={"ros": entry})


def _node_names(names: tuple) -> bool:
    return all(n.strip("/") for n in names)


def wait_for_parameter(what: str) -> Any:
    """The ``wait_for`` parameter of a loop node: nodes (e.g. ``[pam_arm_recorder]``) that
    must be subscribed and matched to ``what`` before the node sends its first message there,
    so that they see the run from t = 0 (discovery between processes can take seconds).
    """
    return parameter((), f"nodes (e.g. [pam_arm_recorder]) that must have subscribed to {what} "
                     "before the run starts, so that they see it from t = 0", item=str,
                     rule=_node_names, rule_text="must be node names", read_only=True)


def realtime_priority_parameter(what: str) -> Any:
    """The ``realtime_priority`` parameter of a loop node: the SCHED_FIFO priority of ``what``
    in realtime mode, as ros2_control's controller manager gives its update loop (50).
    """
    return parameter(50, f"SCHED_FIFO priority of {what} in realtime mode (1-99, as "
                     "ros2_control's controller manager: 50); 0 = normal priority. Where the "
                     "system does not permit it the node says so and runs at normal priority",
                     low=0, high=99, read_only=True)


def specs(config_cls: type) -> Iterator[Spec]:
    """The parameters of a config class, in declaration order.

    Parameters
    ----------
    config_cls : type
        A config dataclass made of :func:`parameter` fields.
    """
    for f in dataclasses.fields(config_cls):
        entry = f.metadata.get("ros")
        if entry is not None:
            yield dataclasses.replace(entry, field=f.name, name=entry.name or f.name)


def spec(config_cls: type, name: str) -> Spec:
    """The schema entry of parameter ``name`` (its ROS name) of a config class."""
    for s in specs(config_cls):
        if s.name == name:
            return s
    raise KeyError(name)


class Config:
    """Base of the frozen config dataclasses: on construction every field is validated by its
    schema entry (and takes the entry's type), then the cross-field rules of :meth:`check`.
    """

    def __post_init__(self) -> None:
        for s in specs(type(self)):
            object.__setattr__(self, s.field, s.validate(getattr(self, s.field)))
        self.check()

    def check(self) -> None:
        """The rules that tie fields together; raise ValueError (see :func:`require`)."""


def from_parameters(config_cls: type, values: dict[str, Any], base: Any = None) -> Any:
    """A config from ROS-named values, the rest from ``base`` (or the defaults).

    Raises ValueError for unknown names or values that break a rule.

    Parameters
    ----------
    config_cls : type
        The config dataclass to make (e.g. :class:`~pam_arm_sim.plant.PlantConfig`).
    values : dict
        ROS parameter name → value, for the parameters to set.
    base : Config, optional
        The config whose values the others keep; None = the defaults.
    """
    by_name = {s.name: s for s in specs(config_cls)}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ValueError(f"unknown parameter(s) {', '.join(unknown)}: "
                         f"known are {', '.join(by_name)}")
    kwargs = dataclasses.asdict(base) if base is not None else {}
    for name, value in values.items():
        kwargs[by_name[name].field] = value
    return config_cls(**kwargs)


def to_parameters(config: Any) -> dict[str, Any]:
    """ROS name → value of a config.

    Parameters
    ----------
    config : Config
        A config dataclass made of :func:`parameter` fields.
    """
    return {s.name: getattr(config, s.field) for s in specs(type(config))}


def refuse(where: str, message: str, error: type[Exception] = ValueError) -> NoReturn:
    """Raise ``error("where: message")``: what is wrong, after where it is (a key, a
    parameter), for what is not one value against its rule (an unknown key, a rule between
    keys, another check's message given a place).
    """
    raise error(f"{where}: {message}")


def require(ok: bool, name: str, value: Any, rule: str,
            error: type[Exception] = ValueError) -> None:
    """Raise ``error("name = value: rule")`` unless ``ok``."""
    if not ok:
        refuse(f"{name} = {value!r}", rule, error)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def finite(name: str, value: Any, *, low: float | None = None, low_open: bool = False,
           high: float | None = None, high_open: bool = False,
           error: type[Exception] = ValueError) -> float:
    """``value`` as a float, checked finite and within the bounds; ``error`` otherwise."""
    require(_is_number(value), name, value, "must be a number", error)
    value = float(value)
    bounds = _bounds(low, low_open, high, high_open)
    ok = math.isfinite(value) and _within(value, low, low_open, high, high_open)
    require(ok, name, value, "must be finite" + (f" and {bounds}" if bounds else ""), error)
    return value


def integer(name: str, value: Any, *, low: float | None = None, low_open: bool = False,
            high: float | None = None, high_open: bool = False,
            error: type[Exception] = ValueError) -> int:
    """``value`` as an int (a bool is not one), within the bounds; ``error`` otherwise."""
    require(isinstance(value, numbers.Integral) and not isinstance(value, bool), name, value,
            "must be an integer", error)
    value = int(value)
    ok = _within(value, low, low_open, high, high_open)
    require(ok, name, value, "must be " + _bounds(low, low_open, high, high_open), error)
    return value
