"""Argument checks shared by the core's public functions: ValueError naming the argument."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = ['finite_array', 'finite_float', 'positive', 'typed_spec', 'vec3']

FloatArray = NDArray[np.floating[Any]]
T = TypeVar('T')


def finite_array(value: Any, name: str, shape: tuple[int, ...]) -> FloatArray:
    """Return ``value`` as a float array of ``shape``.

    Raises:
        ValueError: the value is not numeric, has another shape, or holds NaN or inf.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name} must be numeric with shape {shape}, got {value!r}') from err
    if arr.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {arr.shape}')
    if not np.isfinite(arr).all():
        raise ValueError(f'{name} must be finite, got {arr.tolist()}')
    return arr


def vec3(value: Any, name: str) -> FloatArray:
    """Return ``value`` as a finite float array of shape (3,)."""
    return finite_array(value, name, (3,))


def finite_float(value: Any, name: str) -> float:
    """Return ``value`` as a finite float.

    Raises:
        ValueError: the value is not a number or not finite.
    """
    if isinstance(value, bool):
        raise ValueError(f'{name} must be a number, got {value!r}')
    try:
        out = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name} must be a number, got {value!r}') from err
    if not np.isfinite(out):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return out


def positive(value: Any, name: str, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0 with ``allow_zero``).

    Raises:
        ValueError: the value is not a number, not finite, or out of range.
    """
    out = finite_float(value, name)
    if out < 0.0 or (out == 0.0 and not allow_zero):
        bound = '>= 0' if allow_zero else '> 0'
        raise ValueError(f'{name} must be finite and {bound}, got {value!r}')
    return out


def typed_spec(spec: Mapping[str, Any], section: str,
               kinds: Mapping[str, tuple[type[T], tuple[str, ...]]],
               extra: tuple[str, ...] = ()) -> tuple[type[T], dict[str, Any], dict[str, Any]]:
    """Split a ``{type: ..., arg: ...}`` mapping into its class, its arguments and extras.

    Args:
        spec: the mapping, e.g. a scenario file's ``trajectory`` section.
        section: its name, for messages.
        kinds: type name -> (class, names of its arguments).
        extra: names accepted besides the type's arguments (returned apart).

    Raises:
        ValueError: unknown type, or a name that is neither an argument nor an extra.
    """
    args = dict(spec)
    kind = args.pop('type', None)
    if kind not in kinds:
        raise ValueError(f'{section}.type must be one of {", ".join(kinds)}, got {kind!r}')
    cls, names = kinds[kind]
    extras = {name: args.pop(name) for name in extra if name in args}
    unknown = sorted(set(args) - set(names))
    if unknown:
        expected = ', '.join((*names, *extra)) or 'none'
        raise ValueError(f'{section}.{unknown[0]} is not an argument of {kind} '
                         f'(expected: {expected})')
    return cls, args, extras
