"""Reading a run's bag: the signals aligned by sample stamp (one pass, rosbags).

Messages the graph's nodes would have dropped are skipped and counted (:mod:`.checks`);
the commands the plant did not apply are told from the applied ones (:mod:`.commands`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from ..bag import BagError, check_bag_dir, read_messages, read_metadata
from ..contract import NS_PER_S, stamp_ns
from .checks import Rejected, Rejections, Sample, decode, screen_stamps
from .columns import read_columns
from .commands import CommandAccount, account_commands

__all__ = ['AXES', 'NS_PER_S', 'OPTIONAL_TOPICS', 'RUN_TOPICS', 'RunData', 'last_status',
           'load_run', 'stamp_ns']


#: Topics a run needs, with their message types.
RUN_TOPICS: dict[str, str] = {
    '/tip/reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    '/tip/state': 'geometry_msgs/msg/PoseStamped',
    '/rod_forces/command': 'sensor_msgs/msg/JointState',
    '/joint_states': 'sensor_msgs/msg/JointState',
}
#: Topics read when present.
OPTIONAL_TOPICS: dict[str, str] = {
    '/disturbance/applied': 'geometry_msgs/msg/WrenchStamped',
    '/cutting/force': 'geometry_msgs/msg/WrenchStamped',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/nc/status': 'diagnostic_msgs/msg/DiagnosticArray',
}
#: The plant's copy of every command it received, bytes as they came: read for the
#: commands in place of /rod_forces/command when the bag has it (a user's shallow command
#: writer may lose samples for a lagging recorder, never for the plant).
RECEIVED_COMMANDS = '/rod_forces/received'
AXES = ('x', 'y', 'z')
#: Types a topic had in bags of earlier versions, read as well: tip/state was a
#: PointStamped (the tip alone) before the 5-DOF machine.
LEGACY_TYPES: dict[str, tuple[str, ...]] = {'/tip/state': ('geometry_msgs/msg/PointStamped',)}


@dataclass(frozen=True)
class RunData:
    """A run's signals at the plant's sample times.

    The samples are the stamps with a reference, a tip state and a joint state, from the
    first command on; a sample's command is the one stamped with it (the one the plant
    applied, if several), else the latest earlier one (realtime runs miss some: the plant
    then holds the latest command). Rejected messages are in none of the arrays.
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
    gantry: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) gantry positions x_g, y_g [m] (0 in head_only, and in a bag from before the
    5-DOF machine, whose gantry did not move)."""
    gantry_forces: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) commanded gantry axis forces [N] (held as ``rod_forces``)."""
    tilts: np.ndarray | None = None
    """(N, 2) true tool tilts alpha, beta [rad] from tip/state's orientation; None in a
    bag whose tip/state is a PointStamped (before the 5-DOF machine)."""
    tilt_reference: np.ndarray | None = None
    """(N, 2) reference tilts [rad] from tip/reference's rotation (meaningful in tcp; the
    identity of head_only references reads 0)."""

    @property
    def kinematics(self) -> str:
        """The machine's kinematic mode, from the bag's custom_data (``machine``);
        head_only for a bag from before the 5-DOF machine."""
        try:
            machine = json.loads(self.custom_data['machine'])
        except (KeyError, ValueError):
            return 'head_only'
        return str(machine.get('kinematics', 'head_only'))
    custom_data: dict[str, str] = field(default_factory=dict)
    disturbance_force: np.ndarray | None = None
    """(N, 3) force at the tool tip over [t_k, t_k+1) [N] (zero at a sample without one),
    or None when the bag has no /disturbance/applied."""
    cutting_force: np.ndarray | None = None
    """(N, 3) the cut's force at the tool tip over [t_k, t_k+1) [N, world] (zero at a sample
    without one), or None when the bag has no /cutting/force (no workpiece)."""
    state_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Stamps of every accepted /joint_states message in bag order [ns] (loop timing)."""
    status: tuple[tuple[int, int], ...] = ()
    """Every nc/status as (stamp [ns], program line), in stamp order (none without a
    program)."""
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
    rejections: Rejections = field(default_factory=Rejections)
    """Messages skipped because the graph's nodes would have dropped them."""
    command_account: CommandAccount = field(default_factory=CommandAccount)
    """The commands against the forces the plant applied."""
    notes: tuple[str, ...] = ()
    """What the reading could not check (reported as warnings)."""

    @property
    def tip_error(self) -> np.ndarray:
        """(N, 3) reference minus true tip position [m]."""
        return np.asarray(self.tip_reference - self.tip)


# -- one pass over the bag -------------------------------------------------------------------

@dataclass
class _Streams:
    samples: dict[str, list[Sample]] = field(default_factory=dict)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    status: list[tuple[int, int]] = field(default_factory=list)
    custom_data: dict[str, str] = field(default_factory=dict)
    rejections: Rejections = field(default_factory=Rejections)
    notes: list[str] = field(default_factory=list)


def _custom_data(bag: Path, reader: AnyReader) -> dict[str, str]:
    """The bag's custom_data: from the open reader's metadata, else from metadata.yaml."""
    metadata = getattr(getattr(reader.readers[0], 'storage', None), 'metadata', None)
    custom = getattr(metadata, 'custom', None)
    if metadata is None or not (custom is None or isinstance(custom, dict)):
        custom = read_metadata(bag).get('custom_data')
    return {str(k): str(v) for k, v in dict(custom or {}).items()}


def status_line(msg: Any) -> tuple[int, int]:
    """An nc/status's stamp [ns] and program line.

    Raises:
        ValueError: the status has no ``line`` value.
    """
    for kv in msg.status[0].values:
        if kv.key == 'line':
            return stamp_ns(msg.header.stamp), int(kv.value)
    raise ValueError('nc/status without line')


def _diagnostics(streams: _Streams, msg: Any) -> None:
    """Keep the values of the newest status of each node (by hardware_id)."""
    for status in msg.status:
        values = {kv.key: kv.value for kv in status.values}
        values['level'] = str(status.level)
        values['message'] = status.message
        streams.diagnostics[status.hardware_id] = values


def _columns(reader: AnyReader, entries: list[tuple[str, str, bytes]],
             role: dict[str, str]) -> dict[str, dict[int, Sample]]:
    """The data topics' messages that share their topic's layout, read as columns
    (:mod:`.columns`): recorded topic -> message index -> sample."""
    raws: dict[str, list[bytes]] = {}
    types: dict[str, set[str]] = {}
    for recorded, msgtype, raw in entries:
        raws.setdefault(recorded, []).append(raw)
        types.setdefault(recorded, set()).add(msgtype)
    return {recorded: read_columns(role[recorded], raws[recorded], next(iter(types[recorded])),
                                   reader.deserialize, reader.typestore.serialize_cdr)
            for recorded in raws
            if role[recorded] not in _NOT_DATA and len(types[recorded]) == 1}


#: Topics read for their text, not as samples.
_NOT_DATA = ('/diagnostics', '/nc/status')


def _read_streams(bag: Path) -> _Streams:
    """Every run topic of the bag in one pass (rosbags AnyReader), checked as the nodes do.

    A message that does not decode or fails a content check is counted in
    ``rejections`` and skipped; the stamps are screened later (:func:`screen_stamps`).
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
            # the role each read topic plays: the plant's copy of the commands, if there
            role = {t: t for t in wanted}
            if RECEIVED_COMMANDS in names:
                role = {**role, RECEIVED_COMMANDS: '/rod_forces/command'}
                del role['/rod_forces/command']
            else:
                streams.notes.append(f'the bag has no {RECEIVED_COMMANDS} (the plant\'s copy): '
                                     'the commands are those /rod_forces/command recorded')
            connections = [c for c in reader.connections if c.topic in role]
            for c in connections:
                if c.msgtype != wanted[role[c.topic]] \
                        and c.msgtype not in LEGACY_TYPES.get(c.topic, ()):
                    raise BagError(f'bag {bag}: topic {c.topic} has type {c.msgtype}, '
                                   f'not {wanted[role[c.topic]]}')
                streams.samples.setdefault(role[c.topic], [])
            entries = [(c.topic, c.msgtype, raw)
                       for c, _, raw in reader.messages(connections=connections)]
            columns = _columns(reader, entries, role)
            index: dict[str, int] = {}
            for recorded, msgtype, raw in entries:
                topic = role[recorded]
                n = index[recorded] = index.get(recorded, -1) + 1
                sample = columns.get(recorded, {}).get(n)
                if sample is not None:
                    streams.samples[topic].append(sample)
                    continue
                try:
                    msg = reader.deserialize(raw, msgtype)
                except Exception as err:  # rosbags raises assorted errors for bad bytes
                    streams.rejections.add(topic, 'undecodable', f'message {n}: {err}')
                    continue
                if topic == '/diagnostics':
                    _diagnostics(streams, msg)
                    continue
                if topic == '/nc/status':
                    streams.status.append(status_line(msg))
                    continue
                try:
                    streams.samples[topic].append(decode(topic, msg, n))
                except Rejected as err:
                    stamp = getattr(getattr(msg, 'header', None), 'stamp', None)
                    when = '?' if stamp is None else f'{stamp.sec * NS_PER_S + stamp.nanosec}'
                    streams.rejections.add(topic, err.reason, f'stamped {when} ns: {err}')
    except BagError:
        raise
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError) as err:
        raise BagError(f'{bag} is not a readable bag: {err}') from err
    return streams


def _rate_hz(custom_data: dict[str, str]) -> float | None:
    try:
        rate = float(custom_data['rate_hz'])
    except (KeyError, ValueError):
        return None
    return rate if np.isfinite(rate) and rate > 0 else None


def _by_stamp(samples: list[Sample], group: int) -> dict[int, tuple[float, ...]]:
    """Value group ``group`` (1 or 2) of each sample by stamp (stamps are unique here)."""
    return {s.stamp: (s.first if group == 1 else s.second) for s in samples}


def load_run(path: str | Path) -> RunData:
    """Read a bag written by bag_recorder (or any bag with the same topics), in one pass.

    Every message is checked as the graph's nodes check their input; one they would have
    dropped is skipped and counted (``RunData.rejections``, see :mod:`.checks`). The
    samples are the stamps present in /tip/reference, /tip/state and /joint_states, from
    the first /rod_forces/command on; each takes the command of its stamp (the one the
    plant applied, told by the next state's effort, see :mod:`.commands`), else the latest
    earlier one. /disturbance/applied and /diagnostics are read when present.

    Raises:
        BagError: the path is missing or not a readable bag, the bag is empty, it lacks a
            needed topic (the message names it), or no sample is in every needed stream.
    """
    bag = Path(path)
    streams = _read_streams(bag)
    rate_hz = _rate_hz(streams.custom_data)
    notes = tuple(streams.notes)
    if rate_hz is None:
        notes += ("the bag's custom_data has no rate_hz: stamps not checked against the "
                  'step grid',)
    rejections = streams.rejections
    s = {topic: screen_stamps(topic, samples, rate_hz, rejections,
                              order=topic != '/rod_forces/command')
         for topic, samples in streams.samples.items()}
    account, forces = account_commands(s['/joint_states'], s['/rod_forces/command'], rate_hz)
    refs = _by_stamp(s['/tip/reference'], 1)
    ref_tilts = _by_stamp(s['/tip/reference'], 2)
    tips = _by_stamp(s['/tip/state'], 1)
    tilts = _by_stamp(s['/tip/state'], 2)
    states = _by_stamp(s['/joint_states'], 1)
    command_ns = np.array(sorted(forces), dtype=np.int64)
    base = np.array(sorted(set(refs) & set(tips) & set(states)), dtype=np.int64)
    held = np.searchsorted(command_ns, base, side='right') - 1  # latest command at or before
    keep = held >= 0
    stamps, held = [int(k) for k in base[keep]], held[keep]
    if not stamps:
        raise BagError(f'{bag}: no sample has a reference, a tip state, a state and a command '
                       'at or before it')
    efforts = np.array([forces[int(k)] for k in command_ns], dtype=float).reshape(-1, 5)
    joints = np.array([states[k] for k in stamps], dtype=float)
    tool_tilts = None
    if all(len(tilts[k]) == 2 for k in stamps):
        tool_tilts = np.array([tilts[k] for k in stamps], dtype=float)
    disturbance = None
    if '/disturbance/applied' in s:
        pushes = _by_stamp(s['/disturbance/applied'], 1)
        zero = (0.0, 0.0, 0.0)
        disturbance = np.array([pushes.get(k, zero) for k in stamps], dtype=float)
    cutting = None
    if '/cutting/force' in s:
        chips = _by_stamp(s['/cutting/force'], 1)
        cutting = np.array([chips.get(k, (0.0, 0.0, 0.0)) for k in stamps], dtype=float)
    return RunData(time_s=np.array(stamps, dtype=float) / NS_PER_S,
                   tip_reference=np.array([refs[k] for k in stamps], dtype=float),
                   tip=np.array([tips[k] for k in stamps], dtype=float),
                   rod_forces=efforts[held][:, 2:],
                   rod_lengths=joints[:, 2:],
                   gantry=joints[:, :2], gantry_forces=efforts[held][:, :2],
                   tilts=tool_tilts,
                   tilt_reference=np.array([ref_tilts[k] for k in stamps],
                                           dtype=float).reshape(-1, 2),
                   custom_data=streams.custom_data,
                   disturbance_force=disturbance, cutting_force=cutting,
                   state_stamps_ns=np.array([v.stamp for v in s['/joint_states']], np.int64),
                   diagnostics=streams.diagnostics, path=bag,
                   status=tuple(sorted(streams.status)),
                   command_time_s=command_ns.astype(float) / NS_PER_S,
                   commands=efforts[:, 2:],
                   held_commands=int(np.count_nonzero(command_ns[held] != base[keep])),
                   rejections=rejections, command_account=account, notes=notes)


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
