"""Reading a run's bag: the signals aligned by sample stamp (one pass, rosbags)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from ..bagfile import BagError, check_bag_dir, read_messages, read_metadata

__all__ = ['AXES', 'NS_PER_S', 'OPTIONAL_TOPICS', 'RUN_TOPICS', 'RunData', 'last_status',
           'load_run', 'stamp_of']

NS_PER_S = 1_000_000_000

RUN_TOPICS: dict[str, str] = {
    '/tip/reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    '/tip/state': 'geometry_msgs/msg/PointStamped',
    '/rod_forces/command': 'sensor_msgs/msg/JointState',
    '/joint_states': 'sensor_msgs/msg/JointState',
}
#: Topics read when present.
OPTIONAL_TOPICS: dict[str, str] = {
    '/disturbance/applied': 'geometry_msgs/msg/WrenchStamped',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
#: Loop-timing values copied from the plant's last /diagnostics status.
AXES = ('x', 'y', 'z')


def stamp_of(time: Any) -> int:
    """A builtin_interfaces/Time (sec, nanosec) in nanoseconds."""
    return int(time.sec) * NS_PER_S + int(time.nanosec)


@dataclass(frozen=True)
class RunData:
    """A run's signals at the plant's sample times.

    The samples are the stamps with a reference, a tip state and a joint state, from the
    first command on; a sample's command is the one stamped with it, else the latest
    earlier one (realtime runs miss some: the plant then holds the latest command).
    """

    time_s: np.ndarray
    """(N,) sample times [s]."""
    tip_reference: np.ndarray
    """(N, 3) reference tip position [m]."""
    tip: np.ndarray
    """(N, 3) true tip position [m]."""
    rod_forces: np.ndarray
    """(N, 3) commanded rod forces [N] (held from the latest command, see above)."""
    rod_lengths: np.ndarray
    """(N, 3) measured rod lengths [m]."""
    custom_data: dict[str, str] = field(default_factory=dict)
    disturbance_force: np.ndarray | None = None
    """(N, 3) force at the tool tip over [t_k, t_k+1) [N] (zero at a sample without one),
    or None when the bag has no /disturbance/applied."""
    state_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Stamps of every /joint_states message in bag order [ns] (loop timing)."""
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    """Values of the last /diagnostics status of each node (by hardware_id), with
    ``level`` and ``message``."""
    path: Path | None = None
    """Folder of the bag read."""
    command_time_s: np.ndarray | None = None
    """(M,) stamps of every /rod_forces/command [s] (None: the commands are the samples')."""
    commands: np.ndarray | None = None
    """(M, 3) every commanded force [N], by ``command_time_s``."""
    held_commands: int = 0
    """Samples whose command is an earlier one (none had their stamp)."""

    @property
    def tip_error(self) -> np.ndarray:
        """(N, 3) reference minus true tip position [m]."""
        return np.asarray(self.tip_reference - self.tip)


# -- one pass over the bag -------------------------------------------------------------------

_Values = tuple[int, tuple[float, ...], tuple[float, ...]]
"""A decoded sample: stamp [ns], first and second value group."""


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _values_point(msg: Any) -> _Values:
    p = msg.point
    return stamp_of(msg.header.stamp), (float(p.x), float(p.y), float(p.z)), ()


def _values_wrench(msg: Any) -> _Values:
    f, t = msg.wrench.force, msg.wrench.torque
    return (stamp_of(msg.header.stamp), (float(f.x), float(f.y), float(f.z)),
            (float(t.x), float(t.y), float(t.z)))


def _values_joint_state(msg: Any) -> _Values:
    return stamp_of(msg.header.stamp), _floats(msg.position), _floats(msg.effort)


def _values_reference(msg: Any) -> _Values:
    if not msg.points or not msg.points[0].transforms:
        raise ValueError('a tip reference without a point or a transform')
    t = msg.points[0].transforms[0].translation
    return stamp_of(msg.header.stamp), (float(t.x), float(t.y), float(t.z)), ()


#: The values the analysis takes from each data message type (rosbags deserializes).
_DECODERS: dict[str, Callable[[Any], _Values]] = {
    'geometry_msgs/msg/PointStamped': _values_point,
    'geometry_msgs/msg/WrenchStamped': _values_wrench,
    'sensor_msgs/msg/JointState': _values_joint_state,
    'trajectory_msgs/msg/MultiDOFJointTrajectory': _values_reference,
}


@dataclass
class _Streams:
    samples: dict[str, list[_Values]] = field(default_factory=dict)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)


def _custom_data(bag: Path, reader: AnyReader) -> dict[str, str]:
    """The bag's custom_data: from the open reader's metadata, else from metadata.yaml."""
    metadata = getattr(getattr(reader.readers[0], 'storage', None), 'metadata', None)
    custom = getattr(metadata, 'custom', None)
    if metadata is None or not (custom is None or isinstance(custom, dict)):
        custom = read_metadata(bag).get('custom_data')
    return {str(k): str(v) for k, v in dict(custom or {}).items()}


def _read_streams(bag: Path) -> _Streams:
    """Every run topic of the bag in one pass (rosbags AnyReader).

    Every message is deserialized by rosbags.
    """
    check_bag_dir(bag)
    wanted = {**RUN_TOPICS, **OPTIONAL_TOPICS}
    streams = _Streams()
    try:
        with AnyReader([bag]) as reader:
            if reader.message_count == 0:
                raise BagError(f'bag {bag} is empty: it holds no messages')
            streams.custom_data = _custom_data(bag, reader)
            names = sorted({c.topic for c in reader.connections})
            for topic in RUN_TOPICS:
                if topic not in names:
                    raise BagError(f'bag {bag} has no topic {topic}, which the analysis '
                                   f'needs (topics: {", ".join(names)})')
            connections = [c for c in reader.connections if c.topic in wanted]
            for c in connections:
                if c.msgtype != wanted[c.topic]:
                    raise BagError(f'bag {bag}: topic {c.topic} has type {c.msgtype}, '
                                   f'not {wanted[c.topic]}')
                streams.samples.setdefault(c.topic, [])
            for connection, _, raw in reader.messages(connections=connections):
                topic = connection.topic
                try:
                    if topic == '/diagnostics':
                        msg = reader.deserialize(raw, connection.msgtype)
                        for status in msg.status:  # type: ignore[attr-defined]
                            values = {kv.key: kv.value for kv in status.values}
                            values['level'] = str(status.level)
                            values['message'] = status.message
                            streams.diagnostics[status.hardware_id] = values
                        continue
                    decode = _DECODERS[connection.msgtype]
                    streams.samples[topic].append(
                        decode(reader.deserialize(raw, connection.msgtype)))
                except (ValueError, IndexError, AttributeError) as err:
                    raise BagError(f'bag {bag}: cannot decode a message of {topic}: '
                                   f'{err}') from err
    except BagError:
        raise
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError) as err:
        raise BagError(f'{bag} is not a readable bag: {err}') from err
    return streams


def _rows(bag: Path, topic: str, samples: list[_Values], group: int,
          width: int = 3) -> dict[int, tuple[float, ...]]:
    """Value group ``group`` (1 or 2) of each sample by stamp; each must hold ``width``."""
    rows: dict[int, tuple[float, ...]] = {}
    for sample in samples:
        values = sample[1] if group == 1 else sample[2]
        if len(values) != width:
            what = 'effort' if group == 2 and topic != '/disturbance/applied' else 'values'
            raise BagError(f'bag {bag}: {topic} stamped {sample[0]} ns has {len(values)} '
                           f'{what}, expected {width}')
        rows[sample[0]] = values
    return rows


def load_run(path: str | Path) -> RunData:
    """Read a bag written by bag_recorder (or any bag with the same topics), in one pass.

    The samples are the stamps present in /tip/reference, /tip/state and /joint_states,
    from the first /rod_forces/command on; each takes the command of its stamp, else the
    latest earlier one. /disturbance/applied and /diagnostics are read when present.

    Raises:
        BagError: the path is missing or not a readable bag, the bag is empty, it lacks a
            needed topic (the message names it), or no sample is in every needed stream.
    """
    bag = Path(path)
    streams = _read_streams(bag)
    s = streams.samples
    refs = _rows(bag, '/tip/reference', s['/tip/reference'], 1)
    tips = _rows(bag, '/tip/state', s['/tip/state'], 1)
    forces = _rows(bag, '/rod_forces/command', s['/rod_forces/command'], 2)
    states = _rows(bag, '/joint_states', s['/joint_states'], 1)
    command_ns = np.array(sorted(forces), dtype=np.int64)
    base = np.array(sorted(set(refs) & set(tips) & set(states)), dtype=np.int64)
    held = np.searchsorted(command_ns, base, side='right') - 1  # latest command at or before
    keep = held >= 0
    stamps, held = [int(k) for k in base[keep]], held[keep]
    if not stamps:
        raise BagError(f'{bag}: no sample has a reference, a tip state, a state and a command '
                       'at or before it')
    commands = np.array([forces[int(k)] for k in command_ns], dtype=float)
    disturbance = None
    if '/disturbance/applied' in s:
        pushes = _rows(bag, '/disturbance/applied', s['/disturbance/applied'], 1)
        zero = (0.0, 0.0, 0.0)
        disturbance = np.array([pushes.get(k, zero) for k in stamps], dtype=float)
    return RunData(time_s=np.array(stamps, dtype=float) / NS_PER_S,
                   tip_reference=np.array([refs[k] for k in stamps], dtype=float),
                   tip=np.array([tips[k] for k in stamps], dtype=float),
                   rod_forces=commands[held],
                   rod_lengths=np.array([states[k] for k in stamps], dtype=float),
                   custom_data=streams.custom_data,
                   disturbance_force=disturbance,
                   state_stamps_ns=np.array([v[0] for v in s['/joint_states']], np.int64),
                   diagnostics=streams.diagnostics, path=bag,
                   command_time_s=command_ns.astype(float) / NS_PER_S, commands=commands,
                   held_commands=int(np.count_nonzero(command_ns[held] != base[keep])))


def last_status(path: str | Path, node: str) -> dict[str, str]:
    """The values of the last /diagnostics status a node published in the bag.

    Raises:
        BagError: the bag has no /diagnostics, or none from ``node``.
    """
    values: dict[str, str] | None = None
    for _, msg in read_messages(Path(path), '/diagnostics'):
        for status in msg.status:
            if status.hardware_id == node:
                values = {kv.key: kv.value for kv in status.values}
                values['level'] = str(status.level)
                values['message'] = status.message
    if values is None:
        raise BagError(f'{path}: no /diagnostics status from {node}')
    return values
