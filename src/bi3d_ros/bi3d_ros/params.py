"""Parameter declaration helpers: every parameter gets a descriptor, ranges where numeric."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node


def declare_int(node: Node, name: str, default: int, description: str, low: int, high: int,
                read_only: bool = False) -> int:
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER, description=description, read_only=read_only,
        integer_range=[IntegerRange(from_value=low, to_value=high, step=1)],
    )
    return node.declare_parameter(name, default, descriptor).value


def declare_float(node: Node, name: str, default: float, description: str, low: float,
                  high: float, read_only: bool = False) -> float:
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE, description=description, read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)],
    )
    return node.declare_parameter(name, default, descriptor).value


def declare_value(node: Node, name: str, default: Any, description: str,
                  read_only: bool = False) -> Any:
    """A string, bool or array parameter (type taken from ``default``)."""
    types = {str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL}
    if isinstance(default, list):
        param_type = ParameterType.PARAMETER_STRING_ARRAY
    else:
        param_type = types[type(default)]
    descriptor = ParameterDescriptor(type=param_type, description=description,
                                     read_only=read_only)
    return node.declare_parameter(name, default, descriptor).value
