"""Offline analysis of a run's bag: the signals aligned by sample stamp, and run metrics.

Everything here reads the bag only (rosbags), never the live graph. A run is read in one
pass over the bag (:func:`load_run`); :func:`analyze_run` computes the metrics of
issue 4 from it (tip error per axis and in norm, convergence, rod force range and rate,
the disturbance's effect and the recovery from it, loop timing);
:func:`analyze_bag` and :func:`compare_bags` add the files the ``engraver analyze`` and
``engraver compare`` commands write (metrics.json, markdown/CSV tables, PNG figures, the
latter through :mod:`engraver_ros.plots`, imported only when figures are drawn).

Conventions: times are the sim times of the sample stamps [s]; the tip error is the
reference minus the true tip position [m] in base_link; rod forces are the commanded ones
(``rod_forces/command`` effort) [N].
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from .bagfile import BagError, check_bag_dir, read_messages, read_metadata

__all__ = [
    'DEFAULT_BAND_M',
    'DEFAULT_SETTLE_S',
    'AnalysisResult',
    'ComparisonResult',
    'RunData',
    'analysis_dir',
    'analyze_bag',
    'analyze_run',
    'bench_analysis',
    'compare_bags',
    'format_metrics',
    'last_status',
    'load_run',
    'run_metrics',
    'settle_default_s',
    'time_inside',
]

NS_PER_S = 1_000_000_000

#: Band of the convergence and recovery times [m] (1 mm).
DEFAULT_BAND_M = 1e-3
#: Start of the settled window [s], unless the run is shorter than twice this.
DEFAULT_SETTLE_S = 3.0
#: A disturbance sample counts as a push when its force norm exceeds this [N].
DISTURBANCE_THRESHOLD_N = 1e-9

#: Topics a run needs, with their message types.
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
PLANT_TIMING_KEYS = ('latency_p50_ms', 'latency_p99_ms', 'latency_max_ms', 'achieved_rate_hz',
                     'periods', 'missed_periods', 'skipped_periods', 'missed_fraction',
                     'real_time_factor', 'saturated_steps')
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


# -- metrics ---------------------------------------------------------------------------------

def settle_default_s(end_s: float) -> float:
    """The default settled-window start [s]: 3 s, or half a run ending before 6 s."""
    return min(DEFAULT_SETTLE_S, 0.5 * end_s)


def run_metrics(path: str | Path, settle_s: float | None = None) -> dict[str, Any]:
    """Tip error RMS and max (whole run and after ``settle_s``), rod force range.

    Args:
        settle_s: start of the settled window [s]; default 3 s, or half a shorter run.
    """
    run = load_run(path)
    end = float(run.time_s[-1])
    settle = settle_default_s(end) if settle_s is None else settle_s
    norm = np.linalg.norm(run.tip_error, axis=1)
    late = norm[run.time_s >= settle]
    if late.size == 0:
        late = norm[-1:]
    return {
        'law': run.custom_data.get('law', ''),
        'scenario': run.custom_data.get('scenario', ''),
        'samples': int(run.time_s.size),
        'settle_s': settle,
        'tip_error_rms_m': float(np.sqrt(np.mean(norm ** 2))),
        'tip_error_max_m': float(np.max(norm)),
        'settled_tip_error_rms_m': float(np.sqrt(np.mean(late ** 2))),
        'settled_tip_error_max_m': float(np.max(late)),
        'rod_force_min_n': float(np.min(run.rod_forces)),
        'rod_force_max_n': float(np.max(run.rod_forces)),
    }


def time_inside(time_s: np.ndarray, values: np.ndarray, limit: float,
                start: int = 0) -> float | None:
    """The first sample time from which ``values <= limit`` holds to the end.

    Args:
        time_s: (N,) sample times [s].
        values: (N,) the signal (same unit as ``limit``).
        limit: The bound.
        start: First sample index considered.

    Returns:
        The time [s] of the first sample (at or after ``start``) after the last one
        outside the limit, ``time_s[start]`` when none is outside, or None when the last
        sample is outside (it never settles).
    """
    outside = np.flatnonzero(values[start:] > limit)
    if outside.size == 0:
        return float(time_s[start])
    last = start + int(outside[-1])
    if last == values.size - 1:
        return None
    return float(time_s[last + 1])


def _stats(values: np.ndarray) -> dict[str, float]:
    return {'max_m': float(np.max(values)), 'min_m': float(np.min(values)),
            'rms_m': float(np.sqrt(np.mean(values ** 2)))}


def _range(values: np.ndarray, unit: str) -> dict[str, float] | None:
    if values.size == 0:
        return None
    return {f'min_{unit}': float(np.min(values)), f'max_{unit}': float(np.max(values))}


def _intervals(time_s: np.ndarray, active: np.ndarray, period_s: float) -> list[list[float]]:
    """[start, end) [s] of each run of active samples; a run ends at the next sample."""
    edges = np.diff(np.concatenate(([0], active.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out = []
    for i, j in zip(starts, ends, strict=True):
        end = float(time_s[j]) if j < time_s.size else float(time_s[-1]) + period_s
        out.append([float(time_s[i]), end])
    return out


def _disturbance_metrics(run: RunData, norm: np.ndarray, band_m: float,
                         period_s: float) -> dict[str, Any] | None:
    """The effect of the pushes in /disturbance/applied, None without any."""
    if run.disturbance_force is None:
        return None
    magnitude = np.linalg.norm(run.disturbance_force, axis=1)
    active = magnitude > DISTURBANCE_THRESHOLD_N
    if not active.any():
        return None
    t, error, forces = run.time_s, run.tip_error, run.rod_forces
    intervals = _intervals(t, active, period_s)
    first = int(np.flatnonzero(active)[0])
    last = int(np.flatnonzero(active)[-1])
    start_s, end_s = intervals[0][0], intervals[-1][1]
    after = last + 1  # first sample after the last push
    change = forces[first:] - forces[first]
    before_m = float(norm[first])
    level = before_m + band_m
    recovery_at = time_inside(t, norm, level, after) if after < t.size else None
    during, later = error[first:after], error[after:]
    return {
        'pulses': len(intervals),
        'intervals_s': intervals[:100],
        'start_s': start_s,
        'end_s': end_s,
        'lasts_to_end': after >= t.size,
        'peak_force_n': float(np.max(magnitude)),
        'before_error_norm_m': before_m,
        'peak_deviation_m': float(np.max(norm[first:])),
        'peak_deviation_time_s': float(t[first + int(np.argmax(norm[first:]))]),
        'peak_change_m': float(np.max(np.linalg.norm(error[first:] - error[first], axis=1))),
        'error_during': {a: _range(during[:, i], 'm') for i, a in enumerate(AXES)},
        'error_after': {a: _range(later[:, i], 'm') for i, a in enumerate(AXES)},
        'rod_force_change': {
            **{f'rod_{i + 1}': _range(change[:, i], 'n') for i in range(change.shape[1])},
            'all': _range(change, 'n')},
        'recovery_level_m': level,
        'recovery_time_s': None if recovery_at is None else recovery_at - end_s,
    }


def _plant_timing(run: RunData) -> dict[str, float]:
    """PLANT_TIMING_KEYS of the plant's last status (the period figures only in realtime)."""
    status = run.diagnostics.get('plant_simulator', {})
    out = {}
    for key in PLANT_TIMING_KEYS:
        try:
            out[key] = float(status[key])
        except (KeyError, ValueError):
            continue
    if not out.get('periods'):  # lockstep: no wall-clock periods, so no rate nor misses
        for key in ('achieved_rate_hz', 'periods', 'missed_periods', 'skipped_periods',
                    'missed_fraction'):
            out.pop(key, None)
    return out


def _controller_timing(run: RunData) -> dict[str, float]:
    out = {}
    for key, value in run.diagnostics.get('controller', {}).items():
        if key.startswith('compute_'):
            try:
                out[key] = float(value)
            except ValueError:
                continue
    return out


def _rate_hz(run: RunData) -> float | None:
    try:
        rate = float(run.custom_data['rate_hz'])
    except (KeyError, ValueError):
        return None
    return rate if math.isfinite(rate) and rate > 0 else None


def _timing(run: RunData, rate_hz: float | None) -> dict[str, Any]:
    """Sample period statistics from the /joint_states stamps, and the plant's timing."""
    received = run.state_stamps_ns
    stamps = np.unique(received)
    steps_ns = np.diff(stamps).astype(float)  # whole ns: exact sums, no round-off jitter
    steps = steps_ns / NS_PER_S
    if rate_hz is not None:
        nominal = 1.0 / rate_hz
    elif steps.size:
        nominal = float(np.median(steps))
    else:
        nominal = math.nan
    timing: dict[str, Any] = {
        'period_nominal_s': nominal if math.isfinite(nominal) else None,
        'period_mean_s': float(np.mean(steps_ns)) / NS_PER_S if steps.size else None,
        'period_jitter_s': float(np.std(steps_ns)) / NS_PER_S if steps.size else None,
        'period_min_s': float(np.min(steps)) if steps.size else None,
        'period_max_s': float(np.max(steps)) if steps.size else None,
        'missing_samples': 0,
        'gaps': 0,
        'out_of_order': int(np.count_nonzero(np.diff(received) <= 0)),
        'unaligned_samples': int(stamps.size - run.time_s.size),
        'held_commands': run.held_commands,
    }
    if steps.size and math.isfinite(nominal) and nominal > 0:
        periods = np.rint(steps / nominal)
        timing['missing_samples'] = int(np.sum(np.maximum(periods - 1, 0)))
        timing['gaps'] = int(np.count_nonzero(steps > 1.5 * nominal))
    timing['plant'] = _plant_timing(run)
    timing['controller'] = _controller_timing(run)
    return timing


def _check_settings(settle_s: float | None, band_m: float) -> None:
    if settle_s is not None and not (math.isfinite(settle_s) and settle_s >= 0):
        raise ValueError(f'settle_s must be a finite time >= 0 [s], got {settle_s}')
    if not (math.isfinite(band_m) and band_m > 0):
        raise ValueError(f'band_m must be a finite band > 0 [m], got {band_m}')


def analyze_run(run: RunData, *, settle_s: float | None = None,
                band_m: float = DEFAULT_BAND_M) -> dict[str, Any]:
    """The metrics of a run (a JSON-ready mapping; a time that never comes is None).

    - ``tip_error``: per axis ``x``, ``y``, ``z`` (signed) and for the ``norm``: ``max_m``,
      ``min_m``, ``rms_m`` over the whole run and ``settled_*`` from ``settle_s`` on.
    - ``convergence_time_s``: first time after which the error norm stays <= ``band_m``.
    - ``rod_forces``: per rod (``rod_1``..) and ``all``: commanded ``min_n``, ``max_n``,
      ``peak_rate_n_s`` (largest |dF/dt| between consecutive commands, the difference over
      their stamps' interval, one sample period in lockstep [N/s]) and its time, over
      every command in the bag.
    - ``disturbance`` (None without a push in /disturbance/applied): the pushes' intervals
      (a sample's push lasts to the next sample), ``peak_deviation_m`` (largest error norm
      from the first push to the end), ``peak_change_m`` (largest norm of the error's change
      from the pre-disturbance error), ``error_during``/``error_after`` per axis (min..max
      from the first push to the end of the last, and after it), ``rod_force_change``
      (command minus the pre-disturbance command, min..max, from the first push to the
      end), ``recovery_time_s`` (from the end of the last push until the error norm is
      back <= pre-disturbance norm + ``band_m`` and stays; None if it never is or the
      push lasts to the end). The pre-disturbance values are those of the first pushed
      sample: its state and the command answering it precede the push, which acts over
      [t_k, t_k+1).
    - ``timing``: sample period mean, jitter (std of the stamp differences), min, max;
      missing samples and gaps (against ``rate_hz`` of custom_data, else the median
      period); ``unaligned_samples`` (states without a reference or tip state, or before
      the first command), ``held_commands`` (samples without their own command); the
      plant's and controller's last /diagnostics timing values if present (latency
      p50/p99/max in both modes; achieved rate and missed periods in realtime).

    Args:
        run: The run, as load_run() reads it.
        settle_s: Start of the settled window [s]; default 3 s, or half a shorter run.
        band_m: Band of the convergence and recovery times [m].

    Raises:
        ValueError: ``settle_s`` is negative or not finite, ``band_m`` not > 0.
    """
    _check_settings(settle_s, band_m)
    t, error, forces = run.time_s, run.tip_error, run.rod_forces
    end = float(t[-1])
    settle = settle_default_s(end) if settle_s is None else float(settle_s)
    norm = np.linalg.norm(error, axis=1)
    late = t >= settle
    if not late.any():
        late = np.zeros(t.size, dtype=bool)
        late[-1] = True
    tip_error: dict[str, dict[str, float]] = {}
    for name, values in (*((a, error[:, i]) for i, a in enumerate(AXES)), ('norm', norm)):
        whole, settled = _stats(values), _stats(values[late])
        tip_error[name] = {**whole, **{f'settled_{k}': v for k, v in settled.items()}}
    rate_hz = _rate_hz(run)
    dt = np.diff(t)
    period = (1.0 / rate_hz if rate_hz else float(np.median(dt)) if dt.size else math.nan)
    if run.commands is None or run.command_time_s is None:
        command_t, commands = t, forces
    else:
        command_t, commands = run.command_time_s, run.commands
    command_dt = np.diff(command_t)
    rates = (np.abs(np.diff(commands, axis=0)) / command_dt[:, None] if command_dt.size
             else np.zeros((0, commands.shape[1])))
    rod_forces: dict[str, dict[str, float | None]] = {}
    for i in range(commands.shape[1]):
        k = int(np.argmax(rates[:, i])) if rates.size else None
        rod_forces[f'rod_{i + 1}'] = {
            'min_n': float(np.min(commands[:, i])), 'max_n': float(np.max(commands[:, i])),
            'peak_rate_n_s': None if k is None else float(rates[k, i]),
            'peak_rate_time_s': None if k is None else float(command_t[k + 1])}
    peak = max((r for r in rod_forces.values() if r['peak_rate_n_s'] is not None),
               key=lambda r: float(r['peak_rate_n_s'] or 0.0), default=None)
    rod_forces['all'] = {'min_n': float(np.min(commands)), 'max_n': float(np.max(commands)),
                         'peak_rate_n_s': None if peak is None else peak['peak_rate_n_s'],
                         'peak_rate_time_s': None if peak is None else peak['peak_rate_time_s']}
    data = run.custom_data
    return {
        'bag': '' if run.path is None else str(run.path),
        'law': data.get('law', ''),
        'scenario': data.get('scenario', ''),
        'mode': data.get('mode', ''),
        'seed': data.get('seed', ''),
        'rate_hz': rate_hz,
        'samples': int(t.size),
        'start_s': float(t[0]),
        'end_s': end,
        'settle_s': settle,
        'band_m': float(band_m),
        'tip_error': tip_error,
        'convergence_time_s': time_inside(t, norm, band_m),
        'rod_forces': rod_forces,
        'disturbance': _disturbance_metrics(run, norm, band_m, period),
        'timing': _timing(run, rate_hz),
    }


# -- terminal table --------------------------------------------------------------------------

def _num(value: Any, scale: float = 1.0, fmt: str = '.3f', none: str = '-') -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return none
    return format(float(value) * scale, fmt)


def _span(r: dict[str, float] | None, unit: str, scale: float, fmt: str,
          signed: bool = True) -> str:
    if r is None:
        return '-'
    lo, hi = r[f'min_{unit}'] * scale, r[f'max_{unit}'] * scale
    sign = '+' if signed else ''
    return f'{lo:{sign}{fmt}} .. {hi:{sign}{fmt}}'


def format_metrics(metrics: dict[str, Any]) -> str:
    """A readable multi-line table of analyze_run()'s metrics (mm, N, kN/s, ms)."""
    m = metrics
    lines = [f'bag        {m["bag"]}',
             f'run        law {m["law"] or "?"}, scenario {m["scenario"] or "?"}, mode '
             f'{m["mode"] or "?"}, seed {m["seed"] or "-"}, rate {_num(m["rate_hz"], 1, "g")} Hz',
             f'samples    {m["samples"]} ({m["start_s"]:.3f} .. {m["end_s"]:.3f} s)',
             '',
             f'tip error [mm]      whole run: max       min       RMS   | after '
             f'{m["settle_s"]:g} s: max       min       RMS']
    for name in (*AXES, 'norm'):
        e = m['tip_error'][name]
        lines.append(f'  {name:<4}{"":16}{e["max_m"] * 1e3:10.3f}{e["min_m"] * 1e3:10.3f}'
                     f'{e["rms_m"] * 1e3:10.3f}   |{"":11}{e["settled_max_m"] * 1e3:10.3f}'
                     f'{e["settled_min_m"] * 1e3:10.3f}{e["settled_rms_m"] * 1e3:10.3f}')
    conv = m['convergence_time_s']
    lines.append(f'convergence (error norm within {m["band_m"] * 1e3:g} mm to the end): '
                 f'{"never" if conv is None else f"{conv:.3f} s"}')
    lines += ['', 'rod force, commanded     min [N]     max [N]   peak rate [kN/s]  at [s]']
    for name, r in m['rod_forces'].items():
        lines.append(f'  {name:<20}{r["min_n"]:12.2f}{r["max_n"]:12.2f}'
                     f'{_num(r["peak_rate_n_s"], 1e-3, ".3f"):>19}'
                     f'{_num(r["peak_rate_time_s"], 1, ".3f"):>8}')
    d = m['disturbance']
    lines.append('')
    if d is None:
        lines.append('disturbance: none in /disturbance/applied')
    else:
        lines.append(f'disturbance: {d["pulses"]} push(es), {d["start_s"]:.3f} .. '
                     f'{d["end_s"]:.3f} s{" (to the end)" if d["lasts_to_end"] else ""}, '
                     f'peak {d["peak_force_n"]:.1f} N')
        lines.append(f'  peak deviation      {d["peak_deviation_m"] * 1e3:.3f} mm at '
                     f'{d["peak_deviation_time_s"]:.3f} s (error norm before '
                     f'{d["before_error_norm_m"] * 1e3:.3f} mm, largest change '
                     f'{d["peak_change_m"] * 1e3:.3f} mm)')
        for key, label in (('error_during', 'error during [mm]'),
                           ('error_after', 'error after [mm]')):
            spans = '   '.join(f'{a} {_span(d[key][a], "m", 1e3, ".3f")}' for a in AXES)
            lines.append(f'  {label:<20}{spans}')
        change = d['rod_force_change']
        rods = '   '.join(f'{k} {_span(v, "n", 1, ".2f")}' for k, v in change.items()
                          if k != 'all')
        lines.append(f'  rod force change    {_span(change["all"], "n", 1, ".2f")} N '
                     f'({rods})')
        rec = d['recovery_time_s']
        lines.append(f'  recovery (error norm within {d["recovery_level_m"] * 1e3:.3f} mm '
                     f'after the push): {"never" if rec is None else f"{rec:.3f} s"}')
    tm = m['timing']
    lines += ['', f'loop timing (stamps): period mean {_num(tm["period_mean_s"], 1e3)} ms, '
              f'jitter {_num(tm["period_jitter_s"], 1e3, ".4f")} ms, min '
              f'{_num(tm["period_min_s"], 1e3)} .. max {_num(tm["period_max_s"], 1e3)} ms, '
              f'{tm["missing_samples"]} missing sample(s) in {tm["gaps"]} gap(s), '
              f'{tm["out_of_order"]} out of order, {tm["unaligned_samples"]} state(s) unused, '
              f'{tm["held_commands"]} sample(s) on a held command']
    for who in ('plant', 'controller'):
        if tm[who]:
            values = ', '.join(f'{k} {v:g}' for k, v in tm[who].items())
            lines.append(f'  {who} (/diagnostics, last): {values}')
    return '\n'.join(lines)


# -- analyze and compare: files --------------------------------------------------------------

def analysis_dir(bag: str | Path) -> Path:
    """Where ``engraver analyze`` writes by default: the sibling folder ``<bag>.analysis``.

    The bag folder itself stays a clean rosbag2 bag.
    """
    path = Path(bag)
    return path.parent / f'{path.name}.analysis'


@dataclass(frozen=True)
class AnalysisResult:
    """What analyze_bag() computed and wrote."""

    metrics: dict[str, Any]
    """analyze_run()'s metrics."""
    out_dir: Path
    """Folder of the files."""
    files: list[Path]
    """metrics.json and the PNG figures, in that order."""
    run: RunData
    """The run as read from the bag."""


def _title(run: RunData) -> str:
    law = run.custom_data.get('law') or '?'
    scenario = run.custom_data.get('scenario') or '?'
    name = '' if run.path is None else f'\nbag {run.path.name}'
    return f'{law}, {scenario}{name}'


def _spans(metrics: dict[str, Any]) -> list[tuple[float, float]]:
    d = metrics['disturbance']
    return [] if d is None else [(float(a), float(b)) for a, b in d['intervals_s']]


def analyze_bag(bag: str | Path, *, settle_s: float | None = None,
                band_m: float = DEFAULT_BAND_M, out_dir: str | Path | None = None,
                figures: bool = True) -> AnalysisResult:
    """Analyze one bag and write ``metrics.json`` and the figures.

    Files, in ``out_dir`` (default ``<bag>.analysis``, a sibling of the bag folder, so the
    bag stays a clean rosbag2 folder): ``metrics.json`` (analyze_run()'s metrics, SI
    units), ``tip_error.png`` (error x, y, z against time [mm]), ``rod_forces.png``
    (F1..F3 against time [N]), ``tip_path.png`` (tip path and reference in plan view
    x-y [mm]); 1000 x 600 px each.

    Args:
        bag: Folder of the bag.
        settle_s: Start of the settled window [s]; default 3 s, or half a shorter run.
        band_m: Band of the convergence and recovery times [m].
        out_dir: Folder of the files (created).
        figures: Whether to draw the PNG figures.

    Raises:
        BagError: The bag cannot be read or lacks a needed topic.
        ValueError: ``settle_s`` or ``band_m`` is out of range.
        OSError: The files cannot be written.
    """
    _check_settings(settle_s, band_m)
    run = load_run(bag)
    metrics = analyze_run(run, settle_s=settle_s, band_m=band_m)
    out = analysis_dir(bag) if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    target = out / 'metrics.json'
    target.write_text(json.dumps(metrics, indent=2) + '\n', encoding='utf-8')
    files = [target]
    if figures:
        from . import plots

        title, spans = _title(run), _spans(metrics)
        files.append(plots.plot_tip_error(run, out / 'tip_error.png', title=title,
                                          spans=spans))
        files.append(plots.plot_rod_forces(run, out / 'rod_forces.png', title=title,
                                           spans=spans))
        files.append(plots.plot_tip_path(run, out / 'tip_path.png', title=title))
    return AnalysisResult(metrics=metrics, out_dir=out, files=files, run=run)


@dataclass(frozen=True)
class _Column:
    name: str
    """CSV header (snake case, unit last)."""
    header: str
    """Markdown and terminal header."""
    value: Callable[[dict[str, Any]], Any]
    fmt: str = '.3f'


def _dist(key: str, scale: float = 1.0) -> Callable[[dict[str, Any]], Any]:
    def get(m: dict[str, Any]) -> Any:
        d = m['disturbance']
        value = None if d is None else d[key]
        return None if value is None else value * scale
    return get


def _change(bound: str) -> Callable[[dict[str, Any]], Any]:
    def get(m: dict[str, Any]) -> Any:
        d = m['disturbance']
        return None if d is None or d['rod_force_change']['all'] is None else (
            d['rod_force_change']['all'][bound])
    return get


def _tip(name: str) -> Callable[[dict[str, Any]], Any]:
    return lambda m: m['tip_error']['norm'][name] * 1e3


COLUMNS: tuple[_Column, ...] = (
    _Column('bag', 'bag', lambda m: Path(m['bag']).name, 's'),
    _Column('law', 'law', lambda m: m['law'], 's'),
    _Column('scenario', 'scenario', lambda m: m['scenario'], 's'),
    _Column('samples', 'samples', lambda m: m['samples'], 'd'),
    _Column('tip_error_rms_mm', 'RMS [mm]', _tip('rms_m')),
    _Column('tip_error_max_mm', 'max [mm]', _tip('max_m')),
    _Column('settled_tip_error_rms_mm', 'settled RMS [mm]', _tip('settled_rms_m')),
    _Column('settled_tip_error_max_mm', 'settled max [mm]', _tip('settled_max_m')),
    _Column('convergence_time_s', 'convergence [s]', lambda m: m['convergence_time_s']),
    _Column('rod_force_min_n', 'F min [N]', lambda m: m['rod_forces']['all']['min_n'], '.1f'),
    _Column('rod_force_max_n', 'F max [N]', lambda m: m['rod_forces']['all']['max_n'], '.1f'),
    _Column('rod_force_peak_rate_kn_s', 'peak dF/dt [kN/s]',
            lambda m: None if m['rod_forces']['all']['peak_rate_n_s'] is None
            else m['rod_forces']['all']['peak_rate_n_s'] * 1e-3, '.1f'),
    _Column('disturbance_peak_deviation_mm', 'dist. peak [mm]', _dist('peak_deviation_m', 1e3)),
    _Column('disturbance_force_change_min_n', 'dist. dF min [N]', _change('min_n'), '.2f'),
    _Column('disturbance_force_change_max_n', 'dist. dF max [N]', _change('max_n'), '.2f'),
    _Column('recovery_time_s', 'recovery [s]', _dist('recovery_time_s')),
    _Column('period_jitter_ms', 'jitter [ms]',
            lambda m: None if m['timing']['period_jitter_s'] is None
            else m['timing']['period_jitter_s'] * 1e3, '.4f'),
    _Column('missing_samples', 'missing', lambda m: m['timing']['missing_samples'], 'd'),
)


@dataclass(frozen=True)
class ComparisonResult:
    """What compare_bags() computed and wrote."""

    metrics: list[dict[str, Any]]
    """analyze_run()'s metrics, one per bag, in the order given."""
    rows: list[dict[str, Any]]
    """One row per bag: CSV column name -> value (SI-derived units named in the key)."""
    table: str
    """The markdown table (also the terminal's)."""
    out_dir: Path
    files: list[Path]
    """compare.md, compare.csv and the overlay PNG figures, in that order."""


def _cell(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '-'
    return format(value, fmt) if fmt != 's' else str(value).replace('|', '\\|')


def _labels(runs: Sequence[RunData]) -> list[str]:
    """Legend labels: the laws when they differ, else the bag names with the law."""
    laws = [r.custom_data.get('law', '') for r in runs]
    names = ['?' if r.path is None else r.path.name for r in runs]
    if all(laws) and len(set(laws)) == len(laws):
        return laws
    return [f'{n} ({law})' if law else n for n, law in zip(names, laws, strict=True)]


def compare_bags(bags: Sequence[str | Path], *, settle_s: float | None = None,
                 band_m: float = DEFAULT_BAND_M, out_dir: str | Path | None = None,
                 figures: bool = True) -> ComparisonResult:
    """Analyze several bags and write one table of their main metrics and overlay figures.

    Files, in ``out_dir`` (default: the common parent folder of the bags):
    ``compare.md`` (markdown table, a row per bag), ``compare.csv`` (the same, full
    precision), ``compare_error_norm.png`` (tip error norm against time [mm], one line
    per bag) and ``compare_rod_forces.png`` (commanded rod forces [N], one subplot per
    rod); 1000 x 600 px each.

    Args:
        bags: Folders of the bags (at least one).
        settle_s: Start of the settled window [s]; default per bag 3 s, or half a
            shorter run.
        band_m: Band of the convergence and recovery times [m].
        out_dir: Folder of the files (created).
        figures: Whether to draw the PNG figures.

    Raises:
        ValueError: ``bags`` is empty, ``settle_s`` or ``band_m`` is out of range.
        BagError: A bag cannot be read or lacks a needed topic.
        OSError: The files cannot be written.
    """
    if not bags:
        raise ValueError('bags must name at least one bag')
    _check_settings(settle_s, band_m)
    paths = [Path(b) for b in bags]
    runs = [load_run(p) for p in paths]
    metrics = [analyze_run(r, settle_s=settle_s, band_m=band_m) for r in runs]
    if out_dir is None:
        out = Path(os.path.commonpath([str(p.resolve().parent) for p in paths]))
    else:
        out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = [{c.name: c.value(m) for c in COLUMNS} for m in metrics]
    cells = [[_cell(row[c.name], c.fmt) for c in COLUMNS] for row in rows]
    widths = [max(len(c.header), 4, *(len(r[i]) for r in cells)) for i, c in enumerate(COLUMNS)]

    def line(values: Sequence[str]) -> str:
        return '| ' + ' | '.join(v.ljust(w) if c.fmt == 's' else v.rjust(w)
                                 for v, w, c in zip(values, widths, COLUMNS, strict=True)) + ' |'

    rule = '| ' + ' | '.join('-' * w if c.fmt == 's' else '-' * (w - 1) + ':'
                             for w, c in zip(widths, COLUMNS, strict=True)) + ' |'
    table = '\n'.join([line([c.header for c in COLUMNS]), rule, *(line(r) for r in cells)])
    settle_text = 'default (3 s, or half a shorter run)' if settle_s is None else f'{settle_s:g} s'
    md = out / 'compare.md'
    md.write_text(f'# Comparison of {len(rows)} run(s)\n\nSettled window from {settle_text}; '
                  f'convergence and recovery band {band_m * 1e3:g} mm. Tip error = reference '
                  f'minus true tip (norm); rod forces commanded; disturbance figures from the '
                  f'first push on; "-": never, or no disturbance.\n\n{table}\n',
                  encoding='utf-8')
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    writer.writerow([c.name for c in COLUMNS])
    for row in rows:
        writer.writerow(['' if row[c.name] is None else row[c.name] for c in COLUMNS])
    target = out / 'compare.csv'
    target.write_text(buffer.getvalue(), encoding='utf-8')
    files = [md, target]
    if figures:
        from . import plots

        labels = _labels(runs)
        files.append(plots.plot_error_norm_overlay(runs, labels,
                                                   out / 'compare_error_norm.png'))
        files.append(plots.plot_rod_force_overlay(runs, labels,
                                                  out / 'compare_rod_forces.png'))
    return ComparisonResult(metrics=metrics, rows=rows, table=table, out_dir=out,
                            files=files)


def bench_analysis(bag: str | Path, *, repeat: int = 3, figures: bool = False) -> float:
    """Wall time [s] to analyze a bag: read it and compute the metrics (best of ``repeat``).

    Args:
        bag: Folder of the bag (the benchmark's is the 7 s, 1 kHz paper run).
        repeat: Repetitions; the fastest counts.
        figures: Also draw the three figures (into a temporary folder).

    Raises:
        ValueError: ``repeat`` < 1.
        BagError: The bag cannot be read.
    """
    if repeat < 1:
        raise ValueError(f'repeat must be >= 1, got {repeat}')
    best = math.inf
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix='engraver-bench-') as tmp:
            t0 = time.perf_counter()
            if figures:
                analyze_bag(bag, out_dir=tmp)
            else:
                analyze_run(load_run(bag))
            best = min(best, time.perf_counter() - t0)
    return best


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
