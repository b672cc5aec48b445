"""Parameters: declared with descriptors, checked at run time; overrides and files checked."""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.node import Node

from ..contract import MODES
from ..core import ConfigError, MachineParams
from ..core.parameter_files import (
    GRAPH_PARAMETERS,
    NODE_PARAMETERS,
    owns,
    read_parameter_file,
)
from ..core.params import KINEMATICS_MODES, MACHINE_NAMESPACE, check_machine_complete

__all__ = [
    'check_overrides',
    'check_parameter_update',
    'check_params_files',
    'check_value',
    'declare',
    'declare_machine',
    'declare_rate_and_mode',
    'declare_stamp_window',
    'declare_typed_section',
    'params_files',
]


def declare(node: Node, name: str, default: Any, description: str, *,
            read_only: bool = False, low: float | None = None, high: float | None = None,
            choices: Sequence[str] | None = None) -> Any:
    """Declare a parameter with a descriptor (description, range, read-only) and return it.

    The range goes into the descriptor's ``floating_point_range`` / ``integer_range`` for
    scalars and for double and integer arrays alike (``ros2 param describe`` shows it);
    for arrays it applies to every element and is also written into
    ``additional_constraints``. rclpy 7.1.6 enforces a descriptor's range for scalars
    only (``Node._apply_descriptor`` skips arrays), so arrays and ``choices`` are checked
    here at declaration and, at run time, by :func:`check_parameter_update`, which the
    first call installs as an on-set callback of the node.

    Raises:
        rclpy.exceptions.ParameterException: the override's type or value is invalid.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    constraints = []
    if choices:
        constraints.append(f'one of: {", ".join(choices)}')
    is_array = isinstance(default, (list, tuple)) and len(default) > 0
    sample = default[0] if is_array else default
    numeric = isinstance(sample, (int, float)) and not isinstance(sample, bool)
    if numeric and (low is not None or high is not None):
        lo = -math.inf if low is None else low
        hi = math.inf if high is None else high
        if isinstance(sample, int):
            descriptor.integer_range = [IntegerRange(from_value=int(lo) if math.isfinite(lo)
                                                     else -(2 ** 62),
                                                     to_value=int(hi) if math.isfinite(hi)
                                                     else 2 ** 62, step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=lo if math.isfinite(lo) else -sys.float_info.max,
                to_value=hi if math.isfinite(hi) else sys.float_info.max, step=0.0)]
        if is_array:
            constraints.append(f'each element in [{lo:g}, {hi:g}]')
    if constraints:
        descriptor.additional_constraints = '; '.join(constraints)
    if not getattr(node, '_engraver_update_check', False):
        node.add_on_set_parameters_callback(lambda params: check_parameter_update(node, params))
        node._engraver_update_check = True  # type: ignore[attr-defined]
    value = node.declare_parameter(name, default, descriptor).value
    reason = check_value(value, low, high, choices)
    if reason is not None:
        raise InvalidParameterValueException(name, value, reason)
    return value


def check_parameter_update(node: Node, params: Sequence[Any]) -> SetParametersResult:
    """On-set callback of every node: what rclpy does not check for a run-time change.

    Refuses a non-finite double (scalar or element), an array element outside the
    descriptor's range, and a string outside the choices of ``additional_constraints``.
    The reason names the parameter. (Read-only parameters and scalar ranges are refused by
    rclpy itself, before this runs.)
    """
    for p in params:
        try:
            descriptor = node.describe_parameter(p.name)
        except ParameterException:
            continue
        value = p.value
        values = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
        low = high = None
        if descriptor.floating_point_range:
            low = descriptor.floating_point_range[0].from_value
            high = descriptor.floating_point_range[0].to_value
        elif descriptor.integer_range:
            low = descriptor.integer_range[0].from_value
            high = descriptor.integer_range[0].to_value
        choices = None
        text = descriptor.additional_constraints
        if text.startswith('one of: '):
            choices = tuple(text[len('one of: '):].split('; ')[0].split(', '))
        reason = check_value(values if isinstance(value, (list, tuple, np.ndarray)) else value,
                             low, high, choices)
        if reason is not None:
            return SetParametersResult(successful=False, reason=f'{p.name} {reason}')
    return SetParametersResult(successful=True)


def check_value(value: Any, low: float | None, high: float | None,
                choices: Sequence[str] | None) -> str | None:
    """Why ``value`` is outside the range or choices, or None when it is valid."""
    if choices is not None and value not in choices:
        return f'must be one of {", ".join(choices)}, got {value!r}'
    values = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            return f'must be finite, got {value!r}'
        if low is not None and isinstance(v, (int, float)) and v < low:
            return f'must be >= {low}, got {value!r}'
        if high is not None and isinstance(v, (int, float)) and v > high:
            return f'must be <= {high}, got {value!r}'
    return None


def declare_typed_section(node: Node, prefix: str, table: Mapping[str, tuple[Any, str]],
                          args: Mapping[str, Sequence[str]],
                          extra: Sequence[str] = ()) -> dict[str, Any]:
    """Declare ``<prefix>.<name>`` for every row of ``table`` (read-only); return the spec.

    Args:
        table: name -> (default, description); it must have a ``type`` row.
        args: type -> the names that type takes.
        extra: names passed on whatever the type.

    Returns:
        ``{'type': ..., <that type's arguments and the extras>}``, for the core's factory.
    """
    values = {name: declare(node, f'{prefix}.{name}', default, text, read_only=True,
                            choices=tuple(args) if name == 'type' else None)
              for name, (default, text) in table.items()}
    kind = values['type']
    return {'type': kind, **{n: values[n] for n in (*args[kind], *extra)}}


def declare_machine(node: Node) -> MachineParams:
    """Declare every ``machine.*`` parameter (read-only) and build the machine from them.

    Raises:
        ConfigError: the values do not make a valid machine (the message names the field).
    """
    defaults = MachineParams().as_parameters()
    values = {name: declare(node, f'{MACHINE_NAMESPACE}.{name}', default,
                            MachineParams.field_doc(name), read_only=True,
                            choices=KINEMATICS_MODES if name == 'kinematics' else None)
              for name, default in defaults.items()}
    # the parameter files are the machine: a key missing from them is an error, never the
    # dataclass default (declaring with a default only gives the descriptor its type)
    given = {name: v for name, v in values.items()
             if f'{MACHINE_NAMESPACE}.{name}' in node._parameter_overrides}
    check_machine_complete(given, 'parameters')
    return MachineParams.from_mapping(values, source='parameters')


def check_overrides(node: Node) -> None:
    """Refuse overrides (parameter files, ``-p``, ``parameter_overrides``) this node ignores.

    rclpy drops an override of a parameter the node never declares without a word. Call
    this once every parameter is declared: an undeclared override is an error if it lies in
    a namespace the node owns fully, or if no node of the graph declares it
    (``core.parameter_files``: OWNED_NAMESPACES, NODE_PARAMETERS). A key of another node
    (``lead_steps`` in a ``/**`` section reaching the controller) is that node's.

    Raises:
        ConfigError: the first such override, named.
    """
    name = node.get_name()
    for key in sorted(node._parameter_overrides):
        if node.has_parameter(key):
            continue
        if owns(name, key) or key not in GRAPH_PARAMETERS:
            whose = (f'{name} declares no such parameter' if owns(name, key)
                     else 'no node of the graph declares it')
            raise ConfigError(f'unknown parameter {key} ({whose})')


def check_params_files(argv: Sequence[str]) -> None:
    """Check every ``--params-file`` of a node's command line before rclpy reads it.

    rclpy.init turns a missing file or a YAML error into a 16-line RCLError; this gives
    one line naming the file (and line) instead, and applies the graph's strictness to
    the file's keys (``core.parameter_files.read_parameter_file``: a key no node declares,
    or one the section's node does not, a null value, a mixed-type array).

    A ``-p name:=value`` (``--param``; ``node:name:=value`` for one node) is checked
    the same way: its name must be a parameter of some node of the graph (of that node).

    Raises:
        ConfigError: the first bad file or ``-p`` name; the message starts with
            ``<file>[:<line>]:`` or names the argument.
    """
    for path in params_files(argv):
        read_parameter_file(path)
    args = list(argv)
    for i, arg in enumerate(args[:-1]):
        if arg not in ('-p', '--param') or ':=' not in args[i + 1]:
            continue
        target, _, name = args[i + 1].split(':=', 1)[0].rpartition(':')
        node = target.rstrip('/').rsplit('/', 1)[-1] if target else ''
        known = NODE_PARAMETERS.get(node, GRAPH_PARAMETERS)
        if name not in known:
            whose = f'node {node} has no such parameter' if node in NODE_PARAMETERS \
                else 'no node of the graph declares it'
            raise ConfigError(f'{arg} {args[i + 1]}: unknown parameter {name} ({whose})')


def declare_rate_and_mode(node: Node) -> tuple[float, str]:
    """Declare the loop rate [Hz] and the run mode, shared by every node of a graph."""
    rate = declare(node, 'rate_hz', 1000.0, 'loop rate of the plant and controller [Hz]',
                   read_only=True, low=1.0, high=20000.0)
    mode = declare(node, 'mode', 'lockstep', 'lockstep: the plant waits for each command; '
                   'realtime: the plant steps on a wall timer', read_only=True, choices=MODES)
    return float(rate), str(mode)


def declare_stamp_window(node: Node) -> float:
    """Declare ``stamp_window_s``: how far past the newest accepted stamp a message may be."""
    return float(declare(node, 'stamp_window_s', 1.0, 'largest step of sim time from the '
                         'newest accepted stamp to the next; a message stamped beyond it is '
                         'dropped and counted [s]', read_only=True, low=1e-6, high=1e6))


def params_files(args: Sequence[str]) -> list[str]:
    """The files named after each ``--params-file`` in ``args``."""
    return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == '--params-file']

