"""Offline analysis of a run's bag: the signals aligned by sample stamp, and run metrics.

Everything here reads the bag only (rosbags), never the live graph. A run is read in one
pass over the bag (:func:`load_run`, :mod:`.series`); :func:`analyze_run`
(:mod:`.metrics`) computes the run's metrics from it (tip error per axis and in norm,
convergence, rod force range and rate, the disturbance's effect and the recovery from it,
loop timing; rejected messages (:mod:`.checks`), the commands the plant applied
(:mod:`.commands`), fault counters and statuses (:mod:`.faults`: :func:`fault_report`));
:func:`analyze_bag` (:mod:`.report`) and :func:`compare_bags`
(:mod:`.compare`) add the files the ``engraver analyze`` and ``engraver compare`` commands
write (metrics.json, markdown/CSV tables, PNG figures, the latter through
:mod:`.figures`, imported only when figures are drawn).

Conventions: times are the sim times of the sample stamps [s]; the tip error is the
reference minus the true tip position [m] in base_link; rod forces are the commanded ones
(``rod_forces/command`` effort) [N].
"""

from __future__ import annotations

from .checks import REJECT_REASONS, STAMP_WINDOW_S
from .commands import CommandAccount
from .compare import ComparisonResult, compare_bags
from .faults import FAULT_PREFIXES, fault_report
from .metrics import (
    DEFAULT_BAND_M,
    DEFAULT_SETTLE_S,
    analyze_run,
    run_metrics,
    settle_default_s,
    time_inside,
)
from .report import AnalysisResult, analysis_dir, analyze_bag, bench_analysis, format_metrics
from .series import RunData, last_status, load_run

__all__ = [
    'DEFAULT_BAND_M',
    'DEFAULT_SETTLE_S',
    'FAULT_PREFIXES',
    'REJECT_REASONS',
    'STAMP_WINDOW_S',
    'AnalysisResult',
    'CommandAccount',
    'ComparisonResult',
    'RunData',
    'analysis_dir',
    'analyze_bag',
    'analyze_run',
    'bench_analysis',
    'compare_bags',
    'fault_report',
    'format_metrics',
    'last_status',
    'load_run',
    'run_metrics',
    'settle_default_s',
    'time_inside',
]
