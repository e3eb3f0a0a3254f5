"""Declaring ROS parameters with descriptors and ranges, so ROS itself refuses bad values.

A value outside its range, from a YAML file or ``ros2 param set``, is refused by rclpy with the
parameter's name; :func:`run_node` turns the refusal at start-up into one clear log line and a
non-zero exit instead of a traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from jamming_control.errors import ConfigError


class Params:
    """Declare-and-read helpers bound to one node; every call returns the current value."""

    def __init__(self, node: Node, prefix: str = '') -> None:
        self._node = node
        self._prefix = prefix

    def _name(self, name: str) -> str:
        return f'{self._prefix}{name}'

    def _declare(self, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
        full = self._name(name)
        descriptor.name = full
        if self._node.has_parameter(full):
            return self._node.get_parameter(full).value
        return self._node.declare_parameter(full, default, descriptor).value

    def floating(self, name: str, default: float, description: str, low: float, high: float,
                 read_only: bool = True) -> float:
        """A float parameter limited to [low, high] (units belong in ``description``)."""
        descriptor = ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE, description=description, read_only=read_only,
            floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)])
        return float(self._declare(name, float(default), descriptor))

    def integer(self, name: str, default: int, description: str, low: int, high: int,
                read_only: bool = True) -> int:
        """An integer parameter limited to [low, high]."""
        descriptor = ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, description=description, read_only=read_only,
            integer_range=[IntegerRange(from_value=low, to_value=high, step=1)])
        return int(self._declare(name, int(default), descriptor))

    def boolean(self, name: str, default: bool, description: str,
                read_only: bool = True) -> bool:
        """A boolean parameter."""
        descriptor = ParameterDescriptor(type=ParameterType.PARAMETER_BOOL,
                                         description=description, read_only=read_only)
        return bool(self._declare(name, default, descriptor))

    def string(self, name: str, default: str, description: str,
               choices: Sequence[str] | None = None, read_only: bool = True) -> str:
        """A string parameter; with ``choices`` any other value raises ConfigError."""
        text = description if not choices else f"{description} (one of: {', '.join(choices)})"
        descriptor = ParameterDescriptor(type=ParameterType.PARAMETER_STRING,
                                         description=text, read_only=read_only)
        value = str(self._declare(name, default, descriptor))
        if choices is not None and value not in choices:
            raise ConfigError(f"parameter '{self._name(name)}' is '{value}', expected one of: "
                              f"{', '.join(choices)}")
        return value

    def strings(self, name: str, default: Sequence[str], description: str,
                read_only: bool = True) -> list[str]:
        """A string-array parameter. An empty default needs a typed descriptor, given here."""
        descriptor = ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY,
                                         description=description, read_only=read_only)
        full = self._name(name)
        descriptor.name = full
        if self._node.has_parameter(full):
            value = self._node.get_parameter(full).value
        else:
            # rclpy infers BYTE_ARRAY from an empty list: declare by type, then default.
            initial = list(default) if default else Parameter.Type.STRING_ARRAY
            value = self._node.declare_parameter(full, initial, descriptor).value
        return [str(item) for item in (value or [])]
