"""A topic's messages read as columns, when they share one byte layout.

The graph's data topics keep one layout for a whole run (one frame, the same joint names
and array counts), so every message has the first one's length and bytes but for its
stamp and its float64 values. Such messages are read with numpy in one pass, where
deserializing and checking each one costs tens of microseconds a message.

The layout is rosbags': the first message is deserialized, a copy of it with a distinct
sentinel in its stamp and in every float64 field is serialized, and where each sentinel
lands is its field's offset. The checks are the analysis' own (:func:`.checks.decode`),
run on that copy: a value of the sample that is a sentinel comes from its field's
column. A quaternion is not a set of values the checks pass on (they turn it into tilts),
so the checks run again with each distinct quaternion of the stream.

A message of another length, with other bytes outside its stamp and values, with a
non-finite value, or with a quaternion the checks refuse is not read here: it is left to
the per-message path, which keeps or counts it as for any message.
"""

from __future__ import annotations

import copy
import dataclasses
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..contract import NS_PER_S
from .checks import Rejected, Sample, decode

__all__ = ['read_columns']

#: The type whose fields the checks do not pass on one by one.
QUATERNION = 'geometry_msgs/msg/Quaternion'
#: The probe's header stamp (sec, nanosec): distinct from any run's.
_STAMP = (0x2B3C_4D5E, 0x1A2B_3C4D)
_STAMP_BYTES = struct.pack('<iI', *_STAMP)


def _sentinel(i: int) -> float:
    """The ``i``-th probe value: tiny, finite and distinct (no run has such a value)."""
    return -(2.0 ** -700) * (1.0 + i * 2.0 ** -20)


def _plant(msg: Any, slots: list[tuple[Any, str | int]], quaternions: list[Any]) -> None:
    """List every float64 field of ``msg`` (where it is held) and every quaternion, depth
    first in field order (rosbags' serialization order)."""
    if getattr(msg, '__msgtype__', '') == QUATERNION:
        quaternions.append(msg)
    for f in dataclasses.fields(msg):
        value = getattr(msg, f.name)
        if isinstance(value, float):
            slots.append((msg, f.name))
        elif isinstance(value, np.ndarray) and value.dtype == np.float64:
            slots.extend((value, i) for i in range(value.size))
        elif dataclasses.is_dataclass(value):
            _plant(value, slots, quaternions)
        elif isinstance(value, list):
            for item in value:
                if dataclasses.is_dataclass(item):
                    _plant(item, slots, quaternions)


def _set(slot: tuple[Any, str | int], value: float) -> None:
    holder, key = slot
    if isinstance(key, int):
        holder[key] = value
    else:
        setattr(holder, key, value)


@dataclass
class _Layout:
    """Where a stream's stamp and values are, and the probe the checks run on."""

    fixed: np.ndarray
    """(length,) bool: the bytes outside the stamp and the values."""
    stamp_at: int
    """Offset of the header stamp's sec (int32), then nanosec (uint32)."""
    value_bytes: np.ndarray
    """(8 * values,) the offsets of every value's bytes, in probe order."""
    probe: Any
    """The first message with the sentinels in place (its quaternions as the first's)."""
    quaternions: list[tuple[Any, list[int]]]
    """Each quaternion of the probe and the indices of its x, y, z, w values."""


def _layout(first: bytes, msg: Any, msgtype: str,
            serialize: Callable[[Any, str], Any]) -> _Layout | None:
    """The layout of messages like ``first`` (``msg`` deserialized), or None when rosbags'
    serialization of the probe does not show one."""
    probe = copy.deepcopy(msg)
    stamp = getattr(getattr(probe, 'header', None), 'stamp', None)
    if stamp is None:
        return None
    slots: list[tuple[Any, str | int]] = []
    held: list[Any] = []
    _plant(probe, slots, held)
    where = {(id(holder), key): i for i, (holder, key) in enumerate(slots)}
    quaternions = [(q, [where[id(q), a] for a in 'xyzw']) for q in held]
    real = [[float(getattr(q, a)) for a in 'xyzw'] for q in held]
    for i, slot in enumerate(slots):
        _set(slot, _sentinel(i))
    stamp.sec, stamp.nanosec = _STAMP
    serialized = bytes(serialize(probe, msgtype))
    if len(serialized) != len(first) or serialized.count(_STAMP_BYTES) != 1:
        return None
    stamp_at = serialized.index(_STAMP_BYTES)
    fixed = np.ones(len(first), bool)
    fixed[stamp_at:stamp_at + 8] = False
    offsets = []
    for i in range(len(slots)):
        piece = struct.pack('<d', _sentinel(i))
        if serialized.count(piece) != 1:
            return None
        offsets.append(serialized.index(piece))
        fixed[offsets[-1]:offsets[-1] + 8] = False
    ours = np.frombuffer(serialized, np.uint8)
    if not np.array_equal(ours[fixed], np.frombuffer(first, np.uint8)[fixed]):
        return None  # rosbags writes this layout otherwise (its padding, say)
    for (q, _), values in zip(quaternions, real, strict=True):
        q.x, q.y, q.z, q.w = values
    value_bytes = (np.asarray(offsets, np.int64)[:, None] + np.arange(8)).ravel()
    return _Layout(fixed, stamp_at, value_bytes, probe, quaternions)



def _derive(topic: str, layout: _Layout, values: np.ndarray, base: Sample,
            derived: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The outputs the checks derive rather than pass on (tilts, constants) for each row
    (``values``: (rows, values)), running the checks once a distinct quaternion: their
    (rows, len(derived)) values, and which rows the checks accept."""
    picks = [i for _, indices in layout.quaternions for i in indices]
    if not picks:  # constants only: the first message's
        outputs = (*base.first, *base.second)
        row = np.asarray([outputs[e] for e in derived], np.float64)
        return np.tile(row, (len(values), 1)), np.ones(len(values), bool)
    keys = np.ascontiguousarray(values[:, picks]).view(np.uint64)  # by bits: -0.0 is not 0.0
    distinct, inverse = np.unique(keys, axis=0, return_inverse=True)
    table = np.zeros((len(distinct), len(derived)))
    accepted = np.ones(len(distinct), bool)
    for g, key in enumerate(distinct.view(np.float64).tolist()):
        for n, (q, _) in enumerate(layout.quaternions):
            q.x, q.y, q.z, q.w = key[4 * n:4 * n + 4]
        try:
            sample = decode(topic, layout.probe, 0)
        except Rejected:
            accepted[g] = False
            continue
        outputs = (*sample.first, *sample.second)
        table[g] = [outputs[e] for e in derived]
    inverse = inverse.reshape(-1)
    return table[inverse], accepted[inverse]


def read_columns(topic: str, raws: Sequence[bytes], msgtype: str,
                 deserialize: Callable[[bytes, str], Any],
                 serialize: Callable[[Any, str], Any]) -> dict[int, Sample]:
    """The samples of a topic's messages that share the first one's layout, read as
    columns; the checks those would pass are :func:`.checks.decode`'s.

    Args:
        topic: The topic, as :func:`.checks.decode` takes it.
        raws: Its messages' bytes, in recorded order.
        msgtype: Their type.
        deserialize: rosbags' ``Typestore.deserialize_cdr``.
        serialize: rosbags' ``Typestore.serialize_cdr``.

    Returns:
        Index in ``raws`` -> sample, for each message read; the others (another layout,
        a non-finite value, a quaternion the checks refuse, or a first message that does
        not decode) are for the caller to read one by one.
    """
    if not raws:
        return {}
    first = bytes(raws[0])
    try:
        msg = deserialize(first, msgtype)
    except Exception:  # rosbags raises assorted errors for bad bytes: the caller counts it
        return {}
    layout = _layout(first, msg, msgtype, serialize)
    if layout is None:
        return {}
    try:
        base = decode(topic, layout.probe, 0)
    except Rejected:
        return {}
    if base.stamp != _STAMP[0] * NS_PER_S + _STAMP[1]:
        return {}
    outputs = (*base.first, *base.second)
    count = layout.value_bytes.size // 8
    sentinels = {_sentinel(i): i for i in range(count)}
    column = [sentinels.get(v) for v in outputs]
    rows = [i for i, raw in enumerate(raws) if len(raw) == len(first)]
    table = np.frombuffer(b''.join(raws[i] for i in rows), np.uint8).reshape(len(rows), -1)
    ok = (table[:, layout.fixed] == np.frombuffer(first, np.uint8)[layout.fixed]).all(axis=1)
    values = np.ascontiguousarray(table[:, layout.value_bytes]).view('<f8')
    ok &= np.isfinite(values).all(axis=1)
    at = layout.stamp_at
    sec = np.ascontiguousarray(table[:, at:at + 4]).view('<i4')[:, 0].astype(np.int64)
    nsec = np.ascontiguousarray(table[:, at + 4:at + 8]).view('<u4')[:, 0].astype(np.int64)
    stamps = (sec * NS_PER_S + nsec).tolist()
    out = np.empty((len(rows), len(outputs)))
    passed = [(e, c) for e, c in enumerate(column) if c is not None]
    out[:, [e for e, _ in passed]] = values[:, [c for _, c in passed]]
    derived = [e for e, c in enumerate(column) if c is None]
    if derived:
        out[:, derived], accepted = _derive(topic, layout, values, base, derived)
        ok &= accepted
    split = len(base.first)
    lists = out.tolist()
    return {rows[j]: Sample(stamps[j], tuple(lists[j][:split]), tuple(lists[j][split:]), rows[j])
            for j in np.flatnonzero(ok).tolist()}
