"""The metrics a sweep keeps: a name for each figure of the analysis (`engraver analyze`'s
metrics.json), its unit in the name, where it is in the analysis' mapping.

A figure the run does not have (a recovery time without a push, a contour without a part
program) is kept as NaN in the table; the row's ``missing`` column names those metrics.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ['LATE_COMMAND_S', 'METRICS', 'Metric', 'pick']


@dataclass(frozen=True)
class Metric:
    """One kept figure: where it is in the analysis' metrics, and what it is."""

    path: tuple[str, ...]
    """Keys into the analysis' mapping."""
    text: str
    """What it is, with its unit."""
    combine: Callable[[Sequence[float]], float] | None = None
    """For a figure made of several (the larger magnitude of a min and a max)."""
    paths: tuple[tuple[str, ...], ...] = ()
    """The figures ``combine`` takes."""


def _peak(values: Sequence[float]) -> float:
    return max(abs(v) for v in values)


def _peak_of(*paths: tuple[str, ...]) -> dict[str, Any]:
    return {'path': (), 'combine': _peak, 'paths': paths}


#: The command delay ``delayed_gain_margin`` holds the loop to [s]: the realtime graph's
#: p99 latency from a state to its command at 1 kHz on a 2-core host (docs/graph.md),
#: rounded up to whole milliseconds.
LATE_COMMAND_S = 0.005

#: Every metric a sweep may keep, by name.
METRICS: dict[str, Metric] = {
    'tip_error_rms_m': Metric(('tip_error', 'norm', 'rms_m'),
                              "tip error norm's RMS over the run [m]"),
    'tip_error_max_m': Metric(('tip_error', 'norm', 'max_m'),
                              'largest tip error norm over the run [m]'),
    'settled_tip_error_rms_m': Metric(('tip_error', 'norm', 'settled_rms_m'),
                                      "tip error norm's RMS from settle_s on [m]"),
    'settled_tip_error_max_m': Metric(('tip_error', 'norm', 'settled_max_m'),
                                      'largest tip error norm from settle_s on [m]'),
    'convergence_time_s': Metric(('convergence_time_s',),
                                 'time after which the error norm stays within the band [s]'),
    'rod_force_peak_n': Metric(text='largest commanded rod force magnitude [N]',
                               **_peak_of(('rod_forces', 'all', 'min_n'),
                                          ('rod_forces', 'all', 'max_n'))),
    'rod_force_rate_peak_n_s': Metric(('rod_forces', 'all', 'peak_rate_n_s'),
                                      'largest commanded rod force rate [N/s]'),
    'settled_rod_force_peak_n': Metric(text='largest commanded rod force magnitude from '
                                            'settle_s on [N]',
                                       **_peak_of(('rod_forces', 'all', 'settled_min_n'),
                                                  ('rod_forces', 'all', 'settled_max_n'))),
    'settled_rod_force_rate_peak_n_s': Metric(('rod_forces', 'all', 'settled_peak_rate_n_s'),
                                              'largest commanded rod force rate from '
                                              'settle_s on [N/s]'),
    'rod_rate_peak_m_s': Metric(('rod_rates', 'all', 'peak_m_s'),
                                'largest rod rate |L\'| over a sample interval [m/s]'),
    'settled_rod_rate_peak_m_s': Metric(('rod_rates', 'all', 'settled_peak_m_s'),
                                        'largest rod rate |L\'| over a sample interval from '
                                        'settle_s on [m/s]'),
    'gantry_force_peak_n': Metric(text='largest commanded gantry force magnitude [N]',
                                  **_peak_of(('gantry_forces', 'gantry_x', 'min_n'),
                                             ('gantry_forces', 'gantry_x', 'max_n'),
                                             ('gantry_forces', 'gantry_y', 'min_n'),
                                             ('gantry_forces', 'gantry_y', 'max_n'))),
    'recovery_time_s': Metric(('disturbance', 'recovery_time_s'),
                              "from the push's end until the error is back within the band "
                              'of its level before the push [s]'),
    'peak_deviation_m': Metric(('disturbance', 'peak_deviation_m'),
                               'largest error norm from the first push on [m]'),
    'peak_change_m': Metric(('disturbance', 'peak_change_m'),
                            "largest change of the error from its level before the push [m]"),
    'rod_force_change_peak_n': Metric(text='largest change of a rod force from before '
                                           'the push [N]',
                                      **_peak_of(('disturbance', 'rod_force_change', 'all',
                                                  'min_n'),
                                                 ('disturbance', 'rod_force_change', 'all',
                                                  'max_n'))),
    'loop_radius': Metric(('loop_radius',),
                          "the sampled error loop's spectral radius at home at the run's rate "
                          '(stable below 1; the margin is 1 minus it) [-]'),
    'gain_margin': Metric(('gain_margin',),
                          "the factor on the law's gains (for computed torque: on the model's "
                          'masses) at which the sampled error loop at home turns unstable [-]'),
    'delayed_gain_margin': Metric(('delayed_gain_margin',),
                                  'gain_margin with every command LATE_COMMAND_S late, in '
                                  "whole periods (a realtime plant applies a late controller's "
                                  'command when it comes) [-]'),
    'end_s': Metric(('end_s',), "the run's last sample [s] (a program's end moves with the "
                    'feed override)'),
    'contour_max_m': Metric(('contour', 'max_m'),
                            "largest distance of the true tip from the program's path [m]"),
    'contour_rms_m': Metric(('contour', 'rms_m'),
                            "RMS distance of the true tip from the program's path [m]"),
    'settled_contour_max_m': Metric(('contour', 'settled_max_m'),
                                    "largest distance from the program's path from settle_s "
                                    'on [m]'),
    'settled_contour_rms_m': Metric(('contour', 'settled_rms_m'),
                                    "RMS distance from the program's path from settle_s on [m]"),
    'depth_rms_m': Metric(('engraving', 'depth_rms_m'),
                          'RMS of the cut surface minus the intended one over the engraved '
                          'area [m]'),
    'gouge_max_m': Metric(('engraving', 'gouge_max_m'),
                          'deepest cut below the intended surface [m]'),
    'excess_max_m': Metric(('engraving', 'excess_max_m'),
                           'most material left above the intended surface [m]'),
    'width_error_rms_m': Metric(('engraving', 'width_error_rms_m'),
                                "RMS of the grooves' width minus the intended at the stations "
                                '[m]'),
    'removed_m3': Metric(('engraving', 'removed_m3'), 'volume the cut removed [m^3]'),
    'cutting_force_peak_n': Metric(('engraving', 'peak_force_n'),
                                   "largest cutting force's magnitude [N]"),
    'tool_axis_max_rad': Metric(('tool_axis', 'max_rad'),
                                'largest angle between the reference and true tool axes '
                                '[rad] (tcp)'),
}


def _get(metrics: Mapping[str, Any], path: tuple[str, ...]) -> float | None:
    value: Any = metrics
    for key in path:
        if not isinstance(value, Mapping) or value.get(key) is None:
            return None
        value = value[key]
    return float(value)


def pick(metrics: Mapping[str, Any], names: Sequence[str]) -> tuple[dict[str, float], list[str]]:
    """The named figures of the analysis' ``metrics`` (NaN where the run has none), and
    the names of those it has none of."""
    out: dict[str, float] = {}
    missing = []
    for name in names:
        metric = METRICS[name]
        if metric.combine is None:
            value = _get(metrics, metric.path)
        else:
            parts = [_get(metrics, p) for p in metric.paths]
            value = None if any(p is None for p in parts) else \
                metric.combine([p for p in parts if p is not None])
        if value is None:
            missing.append(name)
        out[name] = math.nan if value is None else value
    return out, missing
