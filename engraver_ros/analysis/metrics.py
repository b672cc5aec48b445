"""Run metrics from a read run: tip error, convergence, rod forces, disturbance, timing."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..contract import NS_PER_S
from ..core.machine_simulate import tool_axis_angle
from .contour import contour_metrics
from .engraving import Engraving, engraving_metrics, run_engraving
from .faults import run_faults
from .series import AXES, RunData, load_run

__all__ = ['DEFAULT_BAND_M', 'DEFAULT_SETTLE_S', 'DISTURBANCE_THRESHOLD_N', 'PLANT_TIMING_KEYS',
           'analyze_run', 'check_settings', 'run_metrics', 'settle_default_s', 'time_inside']

#: Band of the convergence and recovery times [m] (1 mm).
DEFAULT_BAND_M = 1e-3
#: Start of the settled window [s], unless the run is shorter than twice this.
DEFAULT_SETTLE_S = 3.0
#: A disturbance sample counts as a push when its force norm exceeds this [N].
DISTURBANCE_THRESHOLD_N = 1e-9

#: Topics a run needs, with their message types.
PLANT_TIMING_KEYS = ('latency_p50_ms', 'latency_p99_ms', 'latency_max_ms', 'achieved_rate_hz',
                     'periods', 'missed_periods', 'skipped_periods', 'missed_fraction',
                     'real_time_factor', 'saturated_steps')


def settle_default_s(end_s: float) -> float:
    """The default settled-window start [s]: 3 s, or half a run ending before 6 s."""
    return min(DEFAULT_SETTLE_S, 0.5 * end_s)


def run_metrics(path: str | Path, settle_s: float | None = None) -> dict[str, Any]:
    """Tip error RMS and max (whole run and after ``settle_s``), rod force range, faults.

    bringup's summary. Also every item of :func:`~.faults.fault_report` (``faults``,
    ``faults_total``, ``node_status``, ``rejected_messages``, ``rejected_total``,
    ``commands``, ``warnings``), from the same single read of the bag, and ``engraving``
    (None without a workpiece): the overall figures of :func:`.engraving.engraving_metrics`.

    Args:
        settle_s: start of the settled window [s]; default 3 s, or half a shorter run.
    """
    run = load_run(path)
    engraving = run_engraving(run, per_line=False)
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
        'states': int(run.state_stamps_ns.size),
        'settle_s': settle,
        'tip_error_rms_m': float(np.sqrt(np.mean(norm ** 2))),
        'tip_error_max_m': float(np.max(norm)),
        'settled_tip_error_rms_m': float(np.sqrt(np.mean(late ** 2))),
        'settled_tip_error_max_m': float(np.max(late)),
        'rod_force_min_n': float(np.min(run.rod_forces)),
        'rod_force_max_n': float(np.max(run.rod_forces)),
        'engraving': None if engraving is None else {
            k: v for k, v in engraving_metrics(engraving).items() if k != 'per_line'},
        **run_faults(run),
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
    """The effect of the pushes in /disturbance/applied, None without any.

    The pushes' intervals (a sample's push lasts to the next sample), ``peak_deviation_m``
    (largest error norm from the first push to the end), ``peak_change_m`` (largest norm of
    the error's change from the pre-disturbance error), ``error_during``/``error_after`` per
    axis (min..max from the first push to the end of the last, and after it),
    ``rod_force_change`` (command minus the pre-disturbance command, min..max, from the
    first push to the end), ``recovery_time_s`` (from the end of the last push until the
    error norm is back <= pre-disturbance norm + ``band_m`` and stays; None if it never is
    or the push lasts to the end). The pre-disturbance values are those of the first
    pushed sample: its state and the command answering it precede the push, which acts
    over [t_k, t_k+1).
    """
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
    """Sample period statistics from the /joint_states stamps, and the plant's timing.

    Sample period mean, jitter (std of the stamp differences), min, max; missing samples
    and gaps (against ``rate_hz`` of custom_data, else the median period);
    ``unaligned_samples`` (states without a reference or tip state, or before the first
    command), ``held_commands`` (samples without their own command), ``out_of_order``
    (joint_states rejected for a duplicate or older stamp); the plant's and controller's
    last /diagnostics timing values if present (latency p50/p99/max in both modes;
    achieved rate and missed periods in realtime).
    """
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
        'out_of_order': sum(n for reason, n in run.rejections.counts.get(
            '/joint_states', {}).items() if reason in ('duplicate_stamp', 'old_stamp')),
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


def check_settings(settle_s: float | None, band_m: float) -> None:
    if settle_s is not None and not (math.isfinite(settle_s) and settle_s >= 0):
        raise ValueError(f'settle_s must be a finite time >= 0 [s], got {settle_s}')
    if not (math.isfinite(band_m) and band_m > 0):
        raise ValueError(f'band_m must be a finite band > 0 [m], got {band_m}')


def _tool_axis(run: RunData, late: np.ndarray) -> dict[str, float] | None:
    """tcp: the angle between the reference and the true tool axis [rad], max and RMS,
    whole run and settled; None in head_only (the head's tilts are not a reference) or
    without tilts in the bag."""
    if run.kinematics != 'tcp' or run.tilts is None or run.tilt_reference is None:
        return None
    angle = tool_axis_angle(run.tilt_reference, run.tilts)

    def stats(values: np.ndarray) -> tuple[float, float]:
        return float(np.max(values)), float(np.sqrt(np.mean(values ** 2)))

    (mx, rms), (smx, srms) = stats(angle), stats(angle[late])
    return {'max_rad': mx, 'rms_rad': rms, 'settled_max_rad': smx, 'settled_rms_rad': srms}


def _settled(time_s: np.ndarray, settle_s: float) -> np.ndarray:
    """The settled window's mask: the samples from ``settle_s`` [s] on, else the last one."""
    late = time_s >= settle_s
    if not late.any():
        late = np.zeros(time_s.size, dtype=bool)
        late[-1] = True
    return late


def _tip_error(error: np.ndarray, norm: np.ndarray, late: np.ndarray
               ) -> dict[str, dict[str, float]]:
    """Per axis and for the norm: max, min and RMS [m], whole run and ``settled_*``."""
    tip_error: dict[str, dict[str, float]] = {}
    for name, values in (*((a, error[:, i]) for i, a in enumerate(AXES)), ('norm', norm)):
        whole, settled = _stats(values), _stats(values[late])
        tip_error[name] = {**whole, **{f'settled_{k}': v for k, v in settled.items()}}
    return tip_error


def _rod_forces(run: RunData, settle_s: float) -> dict[str, dict[str, float | None]]:
    """Per rod (``rod_1``..) and ``all``: the commanded ``min_n``, ``max_n``,
    ``peak_rate_n_s`` (largest |dF/dt| between consecutive commands, the difference over
    their stamps' interval, one sample period in lockstep [N/s]) and its time, over every
    command in the bag (the states' rod forces when the bag has no commands); for ``all``
    also ``settled_min_n``, ``settled_max_n`` and ``settled_peak_rate_n_s`` over the
    commands from ``settle_s`` on (None when none is), apart from the approach."""
    if run.commands is None or run.command_time_s is None:
        command_t, commands = run.time_s, run.rod_forces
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
                         'peak_rate_time_s': None if peak is None else peak['peak_rate_time_s'],
                         **_settled_forces(command_t, commands, rates, settle_s)}
    return rod_forces


def _settled_forces(command_t: np.ndarray, commands: np.ndarray, rates: np.ndarray,
                    settle_s: float) -> dict[str, float | None]:
    """The commanded forces' range [N] and peak rate [N/s] from ``settle_s`` on."""
    late = command_t >= settle_s
    late_rates = rates[late[1:]] if rates.size else rates
    return {'settled_min_n': float(np.min(commands[late])) if late.any() else None,
            'settled_max_n': float(np.max(commands[late])) if late.any() else None,
            'settled_peak_rate_n_s': float(np.max(late_rates)) if late_rates.size else None}


def _rod_rates(run: RunData, settle_s: float) -> dict[str, dict[str, float | None]]:
    """Per rod (``rod_1``..) and ``all``: ``peak_m_s``, the largest |L'| over a sample
    interval (the rod length's change over the interval's time, one period in lockstep
    [m/s]) and ``peak_time_s``, the end of that interval; ``settled_peak_m_s`` over the
    intervals ending from ``settle_s`` on (None when none does)."""
    t, lengths = run.time_s, run.rod_lengths
    rates = (np.abs(np.diff(lengths, axis=0)) / np.diff(t)[:, None] if t.size > 1
             else np.zeros((0, lengths.shape[1])))
    late = t[1:] >= settle_s
    out: dict[str, dict[str, float | None]] = {}
    for i in range(lengths.shape[1]):
        k = int(np.argmax(rates[:, i])) if rates.size else None
        out[f'rod_{i + 1}'] = {
            'peak_m_s': None if k is None else float(rates[k, i]),
            'peak_time_s': None if k is None else float(t[k + 1]),
            'settled_peak_m_s': float(np.max(rates[late, i])) if late.any() else None}
    k = int(np.argmax(np.max(rates, axis=1))) if rates.size else None
    out['all'] = {'peak_m_s': None if k is None else float(np.max(rates[k])),
                  'peak_time_s': None if k is None else float(t[k + 1]),
                  'settled_peak_m_s': float(np.max(rates[late])) if late.any() else None}
    return out


def _gantry_forces(run: RunData) -> dict[str, dict[str, float]] | None:
    """Per gantry axis the commanded ``min_n`` and ``max_n`` [N]; None without gantry forces."""
    if not run.gantry_forces.size:
        return None
    return {name: {'min_n': float(np.min(run.gantry_forces[:, i])),
                   'max_n': float(np.max(run.gantry_forces[:, i]))}
            for i, name in enumerate(('gantry_x', 'gantry_y'))}


def _identity(run: RunData) -> dict[str, Any]:
    """The bag's path and the run's law, scenario, mode and seed (custom_data)."""
    data = run.custom_data
    return {
        'bag': '' if run.path is None else str(run.path),
        'law': data.get('law', ''),
        'scenario': data.get('scenario', ''),
        'mode': data.get('mode', ''),
        'seed': data.get('seed', ''),
    }


def analyze_run(run: RunData, *, settle_s: float | None = None,
                band_m: float = DEFAULT_BAND_M,
                engraving: Engraving | Literal[False] | None = False) -> dict[str, Any]:
    """The metrics of a run (a JSON-ready mapping; a time that never comes is None).

    - ``tip_error``: per axis ``x``, ``y``, ``z`` (signed) and for the ``norm``: ``max_m``,
      ``min_m``, ``rms_m`` over the whole run and ``settled_*`` from ``settle_s`` on.
    - ``convergence_time_s``: first time after which the error norm stays <= ``band_m``.
    - ``rod_forces``: per rod and ``all``, the commanded range and peak rate
      (:func:`_rod_forces`).
    - ``disturbance`` (None without a push in /disturbance/applied): the pushes, the
      deviation and force change they cause and the recovery (:func:`_disturbance_metrics`).
    - ``timing``: the sample period's statistics, missing, unaligned and held samples, and
      the plant's and controller's /diagnostics timing (:func:`_timing`).
    - ``rejected_messages`` (topic -> reason -> count of the messages the nodes would
      have dropped, skipped here; see :mod:`.checks`) and ``rejected_total``;
      ``commands`` (:class:`~.commands.CommandAccount`: applied, not applied, unverified,
      states without an applied command); ``faults`` (node -> fault counter -> last
      value, see :mod:`.faults`), ``faults_total``, ``node_status`` (node -> last level
      and message) and ``warnings`` (one ``WARNING:`` line each; none for a clean run).
    - ``contour`` (None without a part program in the bag): the true tip's distance from
      the programmed path (:mod:`.contour`), max and RMS, whole run and settled, where the
      largest is, and per program line.
    - ``engraving`` (None without a workpiece): the surface rebuilt from the bag against
      the intended one (:func:`.engraving.engraving_metrics`: depth and width errors,
      removed volumes, the peak cutting force, overall and per program line).
    - ``kinematics`` (the machine's mode), ``tool_axis`` (tcp only, else None): the angle
      between the reference and the true tool axis [rad], ``max_rad``, ``rms_rad`` and
      their ``settled_`` values; ``gantry_forces``: per axis the commanded ``min_n`` and
      ``max_n`` (0 in head_only: the gantry is clamped).

    Args:
        run: The run, as load_run() reads it.
        settle_s: Start of the settled window [s]; default 3 s, or half a shorter run.
        band_m: Band of the convergence and recovery times [m].
        engraving: The run's :func:`.engraving.run_engraving` when the caller has it
            (False: rebuilt here).

    Raises:
        ValueError: ``settle_s`` is negative or not finite, ``band_m`` not > 0; the bag's
            program or workpiece cannot be read (:mod:`.program`, :mod:`.engraving`).
    """
    check_settings(settle_s, band_m)
    if engraving is False:
        engraving = run_engraving(run)
    t, error = run.time_s, run.tip_error
    end = float(t[-1])
    settle = settle_default_s(end) if settle_s is None else float(settle_s)
    norm = np.linalg.norm(error, axis=1)
    late = _settled(t, settle)
    rate_hz = _rate_hz(run)
    dt = np.diff(t)
    period = (1.0 / rate_hz if rate_hz else float(np.median(dt)) if dt.size else math.nan)
    return {
        **_identity(run),
        'rate_hz': rate_hz,
        'samples': int(t.size),
        'start_s': float(t[0]),
        'end_s': end,
        'settle_s': settle,
        'band_m': float(band_m),
        'tip_error': _tip_error(error, norm, late),
        'convergence_time_s': time_inside(t, norm, band_m),
        'rod_forces': _rod_forces(run, settle),
        'rod_rates': _rod_rates(run, settle),
        'disturbance': _disturbance_metrics(run, norm, band_m, period),
        'timing': _timing(run, rate_hz),
        'contour': contour_metrics(run, settle),
        'engraving': None if engraving is None else engraving_metrics(engraving),
        'kinematics': run.kinematics,
        'tool_axis': _tool_axis(run, late),
        'gantry_forces': _gantry_forces(run),
        **run_faults(run),
    }
