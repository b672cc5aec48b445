"""CDR bytes of the graph's fixed-layout messages, without rclpy's Python message classes.

The control path's JointStates always carry the same names, so their bytes are a fixed
prefix (the header's stamp aside) followed by three arrays of doubles: packing them with
:mod:`struct` skips rclpy's conversion of a Python message (and rosbags' deserializer on
the way in). Publishers take the bytes (``Publisher.publish(bytes)`` publishes a serialized
message); readers subscribed with ``raw=True`` get bytes.

Layout (ROS 2's default XCDR1, little endian, DDS-XTypes "plain" CDR): a 4-byte
encapsulation header ``00 01 00 00``, then the fields in order, each aligned to its size
(at most 8) counted from the end of that header; strings are a uint32 length (with the
terminating NUL), the bytes and the NUL; sequences a uint32 count and the elements.

test/nodes/test_codec.py checks every function byte for byte against rclpy's own
serialize_message and deserialize_message on random values.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

__all__ = ['FixedCodec', 'JointStateCodec', 'NotThisLayout', 'decode_clock', 'encode_clock',
           'joint_trajectory_codec', 'stamped_codec', 'tip_reference_codec']

#: The encapsulation header of little-endian plain CDR.
CDR_LE = b'\x00\x01\x00\x00'


class NotThisLayout(ValueError):
    """Bytes that are not the layout a codec packs (other names, counts or encoding):
    the caller decodes them with the general deserializer."""


def _pad(offset: int, align: int) -> int:
    return (-offset) % align


def _string(text: str, offset: int) -> bytes:
    """A CDR string at ``offset`` (data offset, after the encapsulation header)."""
    raw = text.encode() + b'\x00'
    return b'\x00' * _pad(offset, 4) + struct.pack('<I', len(raw)) + raw


class JointStateCodec:
    """sensor_msgs/JointState with fixed ``names`` and frame ``frame_id``: position,
    velocity and effort each empty or one value per name.

    Args:
        names: the joint names, in order.
        frame_id: the header's frame.
    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        self.names = tuple(names)
        self.frame_id = frame_id
        n = len(self.names)
        # header.stamp (sec, nanosec) at 0..8, then frame_id, the names
        body = _string(frame_id, 8)
        offset = 8 + len(body)
        names_part = b'\x00' * _pad(offset, 4) + struct.pack('<I', n)
        offset += len(names_part)
        for name in self.names:
            part = _string(name, offset)
            names_part += part
            offset += len(part)
        #: bytes after the stamp up to the first array's count
        self._middle = body + names_part
        #: the middle's content without its padding, as (message offset, bytes) pieces:
        #: what a reader compares (a writer's padding bytes are not defined)
        pads = set(self.padding((0, 0, 0)))
        middle_start = 12
        pieces: list[tuple[int, bytes]] = []
        for i, byte in enumerate(self._middle):
            at = middle_start + i
            if at in pads:
                continue
            if pieces and pieces[-1][0] + len(pieces[-1][1]) == at:
                pieces[-1] = (pieces[-1][0], pieces[-1][1] + bytes([byte]))
            else:
                pieces.append((at, bytes([byte])))
        self._pieces = tuple(pieces)
        self._arrays_at = offset
        self._formats: dict[tuple[int, int, int], tuple[struct.Struct, int]] = {}
        self._n = n

    def _layout(self, counts: tuple[int, int, int]) -> tuple[struct.Struct, int]:
        """The struct of the three arrays with these counts, and its data offset."""
        cached = self._formats.get(counts)
        if cached is not None:
            return cached
        fmt, offset = '<', self._arrays_at
        for count in counts:
            pad = _pad(offset, 4)
            fmt += f'{pad}xI'
            offset += pad + 4
            if count:
                pad = _pad(offset, 8)
                fmt += f'{pad}x{count}d'
                offset += pad + 8 * count
        layout = (struct.Struct(fmt), self._arrays_at)
        self._formats[counts] = layout
        return layout

    def padding(self, counts: tuple[int, int, int]) -> list[int]:
        """Byte offsets (in the whole message) of the alignment padding of a message with
        these array counts: zero here; rclpy leaves them as its buffer had them."""
        pads: list[int] = []
        offset = 8 + 4 + len(self.frame_id) + 1  # after the frame_id string

        def pad_to(align: int) -> None:
            nonlocal offset
            n = _pad(offset, align)
            pads.extend(range(4 + offset, 4 + offset + n))
            offset += n

        pad_to(4)
        offset += 4
        for name in self.names:
            pad_to(4)
            offset += 4 + len(name.encode()) + 1
        for count in counts:
            pad_to(4)
            offset += 4
            if count:
                pad_to(8)
                offset += 8 * count
        return pads

    def encode(self, stamp_ns: int, position: Sequence[float] = (),
               velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
        """The message's CDR bytes, stamped ``stamp_ns`` [ns].

        Raises:
            ValueError: an array is neither empty nor one value per name.
        """
        counts = (len(position), len(velocity), len(effort))
        if any(c not in (0, self._n) for c in counts):
            raise ValueError(f'position, velocity and effort need 0 or {self._n} values, got '
                             f'{counts}')
        packer, _ = self._layout(counts)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        values: list[float | int] = []
        for count, array in zip(counts, (position, velocity, effort), strict=True):
            values.append(count)
            values.extend(float(v) for v in array)
        return (CDR_LE + struct.pack('<iI', sec, nsec) + self._middle
                + packer.pack(*values))

    def decode(self, raw: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...],
                                          tuple[float, ...]]:
        """Stamp [ns], position, velocity and effort of bytes of this layout.

        Raises:
            NotThisLayout: another encapsulation, frame, names, or array counts.
        """
        data = bytes(raw)
        if data[:4] != CDR_LE or any(data[at:at + len(piece)] != piece
                                     for at, piece in self._pieces):
            raise NotThisLayout('not this JointState layout (encapsulation, frame or names)')
        counts = []
        offset = self._arrays_at
        for _ in range(3):
            offset += _pad(offset, 4)
            if 4 + offset + 4 > len(data):
                raise NotThisLayout('JointState bytes end early')
            (count,) = struct.unpack_from('<I', data, 4 + offset)
            if count not in (0, self._n):
                raise NotThisLayout(f'a JointState array of {count} values')
            counts.append(count)
            offset += 4
            if count:
                offset += _pad(offset, 8) + 8 * count
        packer, start = self._layout((counts[0], counts[1], counts[2]))
        if len(data) < 4 + start + packer.size:
            raise NotThisLayout('JointState bytes end early')
        values = packer.unpack_from(data, 4 + start)
        sec, nsec = struct.unpack_from('<iI', data, 4)
        out: list[tuple[float, ...]] = []
        i = 0
        for count in counts:
            i += 1  # the count
            out.append(tuple(values[i:i + count]))
            i += count
        return sec * 1_000_000_000 + nsec, out[0], out[1], out[2]


class FixedCodec:
    """A message whose bytes are fixed but for its header stamp and runs of float64 values:
    the parts after the stamp in field order, each ``('string', text)``,
    ``('count', n)`` (a sequence's uint32 length), ``('int32', v)``, ``('uint32', v)`` or
    ``('doubles', n)`` (n values, given at each encode).

    Args:
        parts: the layout after the header stamp.
    """

    def __init__(self, *parts: tuple[str, Any]) -> None:
        fmt, chunk, offset = '<iI', b'', 8
        self._consts: list[bytes] = []
        self._runs: list[int] = []
        self._padding: list[int] = []

        def pad(align: int) -> bytes:
            nonlocal offset
            n = _pad(offset, align)
            self._padding.extend(range(4 + offset, 4 + offset + n))
            offset += n
            return b'\x00' * n

        for kind, arg in parts:
            if kind == 'doubles':
                chunk += pad(8)
                fmt += f'{len(chunk)}s{arg}d'
                self._consts.append(chunk)
                self._runs.append(int(arg))
                chunk, offset = b'', offset + 8 * int(arg)
                continue
            chunk += pad(4)
            if kind == 'string':
                raw = str(arg).encode() + b'\x00'
                body = struct.pack('<I', len(raw)) + raw
            elif kind in ('count', 'uint32'):
                body = struct.pack('<I', int(arg))
            elif kind == 'int32':
                body = struct.pack('<i', int(arg))
            else:
                raise ValueError(f'FixedCodec: unknown part {kind!r}')
            chunk += body
            offset += len(body)
        if chunk:
            fmt += f'{len(chunk)}s'
        self._tail = chunk
        self._struct = struct.Struct(fmt)
        self.count = sum(self._runs)

    def padding(self) -> list[int]:
        """Byte offsets (in the whole message) of the alignment padding: zero here."""
        return list(self._padding)

    def encode(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        """The message's CDR bytes, stamped ``stamp_ns`` [ns], with ``values`` (every run's,
        in order).

        Raises:
            ValueError: not ``count`` values.
        """
        if len(values) != self.count:
            raise ValueError(f'{self.count} values needed, got {len(values)}')
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        args: list[Any] = [sec, nsec]
        at = 0
        for const, n in zip(self._consts, self._runs, strict=True):
            args.append(const)
            args.extend(values[at:at + n])
            at += n
        if self._tail:
            args.append(self._tail)
        return CDR_LE + self._struct.pack(*args)


def stamped_codec(frame_id: str, count: int) -> FixedCodec:
    """A header with ``frame_id`` followed by ``count`` float64 fields: geometry_msgs
    WrenchStamped (force, then torque: 6), Vector3Stamped (3), PoseStamped (position,
    then orientation x, y, z, w: 7)."""
    return FixedCodec(('string', frame_id), ('doubles', count))


def joint_trajectory_codec(names: Sequence[str]) -> FixedCodec:
    """trajectory_msgs/JointTrajectory of one point with ``names`` (frame ''): positions,
    velocities and accelerations, one value per name each; no effort; time_from_start 0."""
    n = len(names)
    return FixedCodec(('string', ''), ('count', n), *(('string', name) for name in names),
                      ('count', 1), ('count', n), ('doubles', n), ('count', n), ('doubles', n),
                      ('count', n), ('doubles', n), ('count', 0), ('int32', 0), ('uint32', 0))


def tip_reference_codec(frame_id: str, joint: str) -> FixedCodec:
    """trajectory_msgs/MultiDOFJointTrajectory of one point of ``joint`` in ``frame_id``:
    its transform (translation, rotation x, y, z, w), velocity and acceleration twists
    (linear, angular): 19 values; time_from_start 0."""
    return FixedCodec(('string', frame_id), ('count', 1), ('string', joint), ('count', 1),
                      ('count', 1), ('doubles', 7), ('count', 1), ('doubles', 6),
                      ('count', 1), ('doubles', 6), ('int32', 0), ('uint32', 0))


_CLOCK = struct.Struct('<4siI')


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``stamp_ns`` [ns], as CDR bytes."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return _CLOCK.pack(CDR_LE, sec, nsec)


def decode_clock(raw: bytes) -> int:
    """The stamp [ns] of a rosgraph_msgs/Clock's CDR bytes.

    Raises:
        NotThisLayout: not little-endian CDR of a Clock.
    """
    data = bytes(raw)
    if len(data) < _CLOCK.size or data[:4] != CDR_LE:
        raise NotThisLayout('not a little-endian CDR Clock')
    _, sec, nsec = _CLOCK.unpack_from(data)
    return int(sec) * 1_000_000_000 + int(nsec)
