"""Declaring node parameters with descriptors, and refusing overrides nobody declared.

rclpy silently ignores ``-p name:=value`` (and params-file entries) for parameters a node does
not declare, so a typo would run a trial with the default. Every rig node therefore declares
its parameters with :func:`declare` and then calls :func:`reject_undeclared_overrides`, which
fails with the list of valid names. Shared by all three packages (mbc_daq and mbc_profiles
may import mbc_plant).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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


def declare(node: Node, name: str, default: Any, *, description: str,
            float_range: tuple[float, float] | None = None,
            int_range: tuple[int, int] | None = None,
            read_only: bool = False, choices: Sequence[str] | None = None,
            additional_constraints: str = "") -> Any:
    """Declare one parameter with a descriptor (description, range, read_only); its value.

    ``choices`` is checked here (rclpy has no enum constraint) and listed in the descriptor's
    additional_constraints. Out-of-range or wrongly typed overrides raise
    ParameterOverrideError naming the parameter and the allowed range.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    constraints = [additional_constraints] if additional_constraints else []
    if float_range is not None:
        low, high = float_range
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(low), to_value=float(high), step=0.0)]
        constraints.append(f"range [{low:g}, {high:g}]")
    if int_range is not None:
        low_i, high_i = int_range
        descriptor.integer_range = [IntegerRange(from_value=int(low_i), to_value=int(high_i),
                                                 step=1)]
        constraints.append(f"range [{low_i}, {high_i}]")
    if choices is not None:
        constraints.append(f"one of: {', '.join(choices)}")
    descriptor.additional_constraints = "; ".join(constraints)
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except (InvalidParameterValueException, InvalidParameterTypeException,
            ParameterException) as err:
        allowed = descriptor.additional_constraints or f"type of {default!r}"
        raise ParameterOverrideError(
            f"node {node.get_name()}: parameter {name}: {err} (allowed: {allowed})") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise ParameterOverrideError(
            f"node {node.get_name()}: parameter {name} = {value!r} must be finite")
    if choices is not None and value not in choices:
        raise ParameterOverrideError(
            f"node {node.get_name()}: parameter {name} = {value!r} is not one of "
            f"{', '.join(choices)}")
    return value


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
