"""Node parameters as data: one table per node, used to declare them and to print ``--help``.

Every fact about a parameter (name, type, default, range or choices, read_only, description)
is written once, in a :class:`ParamSpec` in the node's module. The node's ``__init__`` declares
its table with :func:`declare_all` (descriptors with description, range, read_only); the
executable's ``--help`` (mbc_plant.ros_main) prints the same table without starting ROS.

Values are checked here, with messages naming the parameter and what is allowed
(:class:`ParameterOverrideError`, exit status 2 in the executables). What a ROS user types is
accepted: ``t_r_s:=3`` for a double (rclpy types it INTEGER), ``m1_r_z:=[2]`` or ``[1, 2]`` for
a double array (rclpy: INTEGER_ARRAY), ``arms:=[L363, L500]`` (STRING_ARRAY) as well as
``arms:=L363,L500`` for a list of names. Those parameters are declared with
``dynamic_typing`` and coerced here. The nodes read their parameters once, when they start, so
every parameter is read-only (``ros2 param set`` is refused rather than ignored); a
dynamically typed one must be.

rclpy silently ignores ``-p name:=value`` (and params-file entries) for parameters a node does
not declare, so a typo would run a trial with the default. Every rig node therefore calls
:func:`reject_undeclared_overrides` after declaring, which fails with the list of valid names.
Shared by all three packages (mbc_daq and mbc_profiles may import mbc_plant).
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node


class ParameterOverrideError(ValueError):
    """A parameter override names no declared parameter or has a bad value/type."""


class ParamKind(Enum):
    """What a parameter holds; the value :func:`declare` returns is in brackets."""

    BOOL = "bool"
    """[bool] true or false."""
    INT = "integer"
    """[int]"""
    DOUBLE = "double"
    """[float] an integer is accepted (``t_r_s:=3``)."""
    STRING = "string"
    """[str]"""
    NAMES = "names"
    """[tuple[str, ...]] a string array ``[a, b]`` or a comma-separated string ``a,b``."""
    DOUBLES = "double array"
    """[tuple[float, ...] | None] ``[1.0, 2.5]``; integers accepted (``[2]``, ``[1, 2]``);
    None (the default) = unset."""


_DYNAMIC = (ParamKind.DOUBLE, ParamKind.NAMES, ParamKind.DOUBLES)
"""Kinds declared with dynamic_typing (rclpy's static types would refuse what users type) and
coerced by :func:`coerce`."""

_SPELLING = {
    ParamKind.BOOL: "true or false",
    ParamKind.INT: "an integer",
    ParamKind.DOUBLE: "a number",
    ParamKind.STRING: "a string",
    ParamKind.NAMES: "a string array [a,b] or a comma-separated string a,b",
    ParamKind.DOUBLES: "an array of numbers, e.g. [1.0,2.5] or [1,2] (ROS refuses integers "
                       "and decimals mixed: [1.0,2.5], not [1,2.5])",
}


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One parameter of a node: everything ``--help`` prints and the declaration uses."""

    name: str
    default: Any
    """The value when not overridden (a tuple for NAMES; None = unset for DOUBLES)."""
    description: str
    kind: ParamKind | None = None
    """None: from the default (bool, int, float, str)."""
    float_range: tuple[float, float] | None = None
    """Inclusive; for DOUBLES it applies to every element."""
    int_range: tuple[int, int] | None = None
    choices: tuple[str, ...] | None = None
    """The allowed values of a STRING, or of every name of a NAMES parameter."""
    read_only: bool = True
    """The nodes read parameters once, at start: a writable one would be set to no effect."""
    constraints: str = ""
    """Further constraints in words (checked elsewhere), shown with the range."""

    def __post_init__(self) -> None:
        if not self.read_only and self.value_kind in _DYNAMIC:
            raise ValueError(f"parameter {self.name}: a {self.value_kind.value} parameter is "
                             "dynamically typed and checked once, so it must be read-only")

    @property
    def value_kind(self) -> ParamKind:
        if self.kind is not None:
            return self.kind
        for python_type, kind in ((bool, ParamKind.BOOL), (int, ParamKind.INT),
                                  (float, ParamKind.DOUBLE), (str, ParamKind.STRING)):
            if isinstance(self.default, python_type):
                return kind
        raise TypeError(f"parameter {self.name}: give the kind of default {self.default!r}")

    def allowed(self) -> str:
        """The constraints in words: range, choices, further constraints ('' if none)."""
        parts = []
        if self.float_range is not None:
            low, high = self.float_range
            parts.append(f"range [{low:g}, {high:g}]")
        if self.int_range is not None:
            parts.append(f"range [{self.int_range[0]}, {self.int_range[1]}]")
        if self.choices is not None:
            parts.append(f"one of: {', '.join(self.choices)}")
        if self.constraints:
            parts.append(self.constraints)
        return "; ".join(parts)

    def type_text(self) -> str:
        """The type as --help shows it, e.g. 'double array' or 'names'."""
        return self.value_kind.value

    def default_text(self) -> str:
        """The default in ROS spelling (what ``-p name:=`` would take)."""
        return format_value(self.default)

    def spelling(self) -> str:
        """How a value is written, e.g. 'an array of numbers, e.g. [1.0, 2.5] or [2]'."""
        return _SPELLING[self.value_kind]

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(description=self.description,
                                         read_only=self.read_only,
                                         additional_constraints=self.allowed(),
                                         dynamic_typing=self.value_kind in _DYNAMIC)
        if self.float_range is not None and self.value_kind is ParamKind.DOUBLE:
            low, high = self.float_range
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
        if self.int_range is not None:
            low_i, high_i = self.int_range
            descriptor.integer_range = [IntegerRange(from_value=int(low_i),
                                                     to_value=int(high_i), step=1)]
        return descriptor


def format_value(value: Any) -> str:
    """A parameter value in ROS spelling: true/false, [a, b], "" for the empty string."""
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if value else '""'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (tuple, list, array.array)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def coerce(spec: ParamSpec, value: Any, *, node_name: str) -> Any:
    """The value as the node uses it (see ParamKind), or ParameterOverrideError saying what is
    allowed."""
    kind = spec.value_kind

    def refuse(why: str) -> ParameterOverrideError:
        allowed = spec.allowed()
        return ParameterOverrideError(
            f"node {node_name}: parameter {spec.name} = {format_value(value)} {why}; allowed: "
            f"{spec.spelling()}" + (f", {allowed}" if allowed else ""))

    scalar = kind is ParamKind.DOUBLE

    def number(item: Any) -> float:
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise refuse("is not a number" if scalar else f"has {item!r}, not a number")
        out = float(item)
        if not math.isfinite(out):
            raise refuse("must be finite" if scalar else f"has {item!r}, not finite")
        if spec.float_range is not None and not spec.float_range[0] <= out <= spec.float_range[1]:
            raise refuse("is outside the range" if scalar else f"has {item!r} outside the range")
        return out

    if kind is ParamKind.DOUBLE:
        return number(value)
    if kind is ParamKind.DOUBLES:
        if value is None:
            return None
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, array.array)):
            raise refuse("is not an array")
        return tuple(number(v) for v in value)
    if kind is ParamKind.NAMES:
        if isinstance(value, (list, tuple)) and not value and not spec.default:
            return ()  # a list that is empty by default: "empty = the default set"
        if isinstance(value, str):
            items = value.split(",")
        elif isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            items = [part for v in value for part in v.split(",")]
        else:
            raise refuse("is not a list of names")
        names = tuple(item.strip() for item in items)
        if not names or any(not n for n in names):
            raise refuse("has an empty name")
        if spec.choices is not None:
            for name in names:
                if name not in spec.choices:
                    raise refuse(f"names {name!r}, not one of {', '.join(spec.choices)}")
        return names
    if spec.choices is not None and value not in spec.choices:
        raise ParameterOverrideError(
            f"node {node_name}: parameter {spec.name} = {value!r} is not one of "
            f"{', '.join(spec.choices)}")
    return value


def declare(node: Node, spec: ParamSpec) -> Any:
    """Declare one parameter with its descriptor; its value as the node uses it (ParamKind).

    Wrongly typed or out-of-range overrides raise ParameterOverrideError naming the parameter
    and what is allowed.
    """
    try:
        value = node.declare_parameter(spec.name, spec_default(spec), spec.descriptor()).value
    except (InvalidParameterValueException, InvalidParameterTypeException,
            ParameterException) as err:
        allowed = spec.allowed()
        raise ParameterOverrideError(
            f"node {node.get_name()}: parameter {spec.name}: {err} (allowed: "
            f"{spec.spelling()}" + (f", {allowed}" if allowed else "") + ")") from None
    if value is None and spec.name in getattr(node, "_parameter_overrides", {}):
        # rclpy types an empty array ([]) as NOT_SET: not the same as leaving it unset
        raise ParameterOverrideError(
            f"node {node.get_name()}: parameter {spec.name} is given but empty; give at least "
            f"one value ({spec.spelling()}) or leave it out")
    return coerce(spec, value, node_name=node.get_name())


def spec_default(spec: ParamSpec) -> Any:
    """The default as rclpy declares it (a NAMES tuple as a string array)."""
    if spec.value_kind is ParamKind.NAMES:
        return list(spec.default)
    return spec.default


def declare_all(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare a node's parameter table; name → value as the node uses it (ParamKind)."""
    return {spec.name: declare(node, spec) for spec in specs}


def undeclared_overrides(node: Node) -> list[str]:
    """Names of parameter overrides (command line, params files, parameter_overrides=) that
    the node did not declare."""
    overrides = getattr(node, "_parameter_overrides", {})
    return sorted(name for name in overrides if not node.has_parameter(name))


def reject_undeclared_overrides(node: Node) -> None:
    """Raise ParameterOverrideError if any override names an undeclared parameter."""
    unknown = undeclared_overrides(node)
    if unknown:
        valid = sorted(node._parameters)  # rclpy has no public listing of declared names
        raise ParameterOverrideError(
            f"node {node.get_name()}: unknown parameter(s) {', '.join(unknown)}; valid "
            f"parameters: {', '.join(valid)}")
