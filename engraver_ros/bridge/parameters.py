"""Parameters between the Foxglove protocol and ROS 2: names, values and types (no rclpy).

A parameter is named in the app as foxglove_bridge names it: the node's fully qualified
name, a dot, the parameter's name (``/controller.controller.computed_torque.kp``). Values
go as ROS 2 ``rcl_interfaces/msg/ParameterValue`` holds them: the type number and the
field of that type (read here from any object with those fields).
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any

import foxglove
from foxglove import ParameterType

__all__ = [
    'ROS_TYPE_NAMES',
    'join_name',
    'ros_value',
    'split_name',
    'to_foxglove',
]

#: rcl_interfaces/msg/ParameterType numbers, and the ParameterValue field of each.
NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, \
    DOUBLE_ARRAY, STRING_ARRAY = range(10)
_FIELDS = {BOOL: 'bool_value', INTEGER: 'integer_value', DOUBLE: 'double_value',
           STRING: 'string_value', BYTE_ARRAY: 'byte_array_value',
           BOOL_ARRAY: 'bool_array_value', INTEGER_ARRAY: 'integer_array_value',
           DOUBLE_ARRAY: 'double_array_value', STRING_ARRAY: 'string_array_value'}
#: The ROS 2 type names, for messages.
ROS_TYPE_NAMES = {NOT_SET: 'not set', BOOL: 'bool', INTEGER: 'integer', DOUBLE: 'double',
                  STRING: 'string', BYTE_ARRAY: 'byte array', BOOL_ARRAY: 'bool array',
                  INTEGER_ARRAY: 'integer array', DOUBLE_ARRAY: 'double array',
                  STRING_ARRAY: 'string array'}


def split_name(name: str) -> tuple[str, str]:
    """(node, parameter) of an app's parameter name ``/node.parameter``.

    Raises:
        ValueError: the name is not a node's name, a dot and a parameter's name.
    """
    node, dot, param = name.partition('.')
    if not node.startswith('/') or not dot or not param or node == '/':
        raise ValueError(f'parameter name {name!r}: expected /<node>.<parameter> (the '
                         "node's fully qualified name, a dot, the parameter's name), as "
                         'the bridge lists them')
    return node, param


def join_name(node: str, param: str) -> str:
    """The app's name of ``node``'s parameter ``param``."""
    return f'{node}.{param}'


def to_foxglove(name: str, value: Any) -> foxglove.Parameter:
    """The Foxglove parameter of a ROS 2 ParameterValue (``type`` and its field), typed so
    that the app keeps a double a double and a byte array bytes."""
    kind = int(value.type)
    if kind == NOT_SET:
        return foxglove.Parameter(name)
    raw = getattr(value, _FIELDS[kind])
    if kind == DOUBLE:
        return foxglove.Parameter(name, value=float(raw), type=ParameterType.Float64)
    if kind == DOUBLE_ARRAY:
        return foxglove.Parameter(name, value=[float(v) for v in raw],
                                  type=ParameterType.Float64Array)
    if kind == BYTE_ARRAY:
        return foxglove.Parameter(name, value=bytes(b[0] if isinstance(b, bytes) else b
                                                    for b in raw),
                                  type=ParameterType.ByteArray)
    if kind == BOOL:
        return foxglove.Parameter(name, value=bool(raw))
    if kind == INTEGER:
        return foxglove.Parameter(name, value=int(raw))
    if kind == STRING:
        return foxglove.Parameter(name, value=str(raw))
    if kind == BOOL_ARRAY:
        return foxglove.Parameter(name, value=[bool(v) for v in raw])
    if kind == INTEGER_ARRAY:
        return foxglove.Parameter(name, value=[int(v) for v in raw])
    return foxglove.Parameter(name, value=[str(v) for v in raw])


def ros_value(param: foxglove.Parameter, current: int) -> tuple[int, Any]:
    """(ROS 2 type number, value) to set for an app's parameter, given the type the
    parameter has now (``current``, NOT_SET if unknown).

    The wire's JSON cannot tell 1.0 from 1: a whole number sent for a double (or a double
    array) is that double, losslessly. Any other value keeps its own type, and the node
    refuses a type it does not take, with its own reason.

    Raises:
        ValueError: the value has no ROS 2 type (a dict, a mixed or nested list, a float
            that is not finite for an integer).
    """
    value = param.get_value()
    hint = param.type
    if value is None:
        raise ValueError(f'{param.name}: no value given (ROS 2 parameters cannot be unset '
                         'from the app)')
    if isinstance(value, bool):
        return BOOL, value
    if isinstance(value, int):
        return (DOUBLE, float(value)) if current == DOUBLE else (INTEGER, value)
    if isinstance(value, float):
        return DOUBLE, value
    if isinstance(value, str):
        if hint == ParameterType.ByteArray:
            return BYTE_ARRAY, base64.b64decode(value)
        return STRING, value
    if isinstance(value, bytes):
        return BYTE_ARRAY, value
    if isinstance(value, list):
        return _array(param.name, value, hint, current)
    raise ValueError(f'{param.name}: a {type(value).__name__} value has no ROS 2 parameter '
                     'type (bool, integer, double, string, or an array of one of them)')


def _array(name: str, values: Sequence[Any], hint: Any, current: int) -> tuple[int, Any]:
    """The ROS 2 array type and value of a list from the app."""
    kinds = {bool if isinstance(v, bool) else type(v) for v in values}
    if not values:
        return (current, []) if current in (BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY,
                                            STRING_ARRAY) else (STRING_ARRAY, [])
    if kinds == {bool}:
        return BOOL_ARRAY, list(values)
    if kinds <= {int, float}:
        if kinds == {int} and hint != ParameterType.Float64Array and current != DOUBLE_ARRAY:
            return INTEGER_ARRAY, list(values)
        floats = [float(v) for v in values]
        if any(not math.isfinite(v) for v in floats) and current == INTEGER_ARRAY:
            raise ValueError(f'{name}: an integer array cannot hold {values!r}')
        return DOUBLE_ARRAY, floats
    if kinds == {str}:
        return STRING_ARRAY, list(values)
    raise ValueError(f'{name}: a list of {", ".join(sorted(k.__name__ for k in kinds))} has '
                     'no ROS 2 parameter type (an array holds one type: bool, integer, '
                     'double or string)')
