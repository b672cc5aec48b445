"""One point of a sweep, on a worker: the one-process loop of its files, its metrics.

:func:`run_point` is what a Dask worker runs. It takes everything it needs (the resolved
run files, not their paths), so a worker on another machine needs the package installed
and nothing else. A point that fails (the plant diverges, the tip leaves the workspace,
a value the law refuses) is a row with status ``error`` and the reason, never an
exception out of the worker.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from typing import Any

from .. import __version__
from ..core.parameter_files import RunFiles
from .metrics import LATE_COMMAND_S, pick
from .points import Point
from .spec import SweepSpec

__all__ = ['PointTask', 'point_row', 'program_text', 'run_point', 'warm_up']


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to run one point."""

    point: Point
    run: RunFiles
    """The point's run files, resolved (:func:`~.points.check_points`)."""
    law: str | None
    rate_hz: float
    """[Hz]"""
    metrics: tuple[str, ...]
    settle_s: float | None
    """[s] (None: the analysis' default)."""
    digest: str
    """The spec's sha256."""
    program_text: str | None = None
    """The part program's text (None: no program): a worker on another machine has no
    copy of the file."""

    @classmethod
    def of(cls, spec: SweepSpec, point: Point, run: RunFiles) -> PointTask:
        """The task of one checked point of ``spec``."""
        return cls(point, run, spec.law, spec.rate_hz, spec.metrics, spec.settle_s,
                   spec.digest, program_text(run))


def program_text(run: RunFiles) -> str | None:
    """The text of the run's part program (None: no program), each file read once."""
    if not run.scenario.is_program:
        return None
    return _read_program(str(run.scenario.trajectory['file']))


@functools.cache
def _read_program(file: str) -> str:
    """The text of the program ``file`` (a path or a config name)."""
    from ..paths import program_file

    return program_file(file).read_text(encoding='utf-8')


def warm_up() -> None:
    """Import what a point runs (the loop, the analysis), once per worker process: the
    cluster's start-up, not the first point's cost."""
    from .. import simulation  # noqa: F401
    from ..analysis import metrics  # noqa: F401


def _analyze(task: PointTask) -> tuple[dict[str, float], list[str]]:
    """Run the loop and analyze it: the kept metrics, and those the run has none of."""
    from ..analysis.metrics import analyze_run
    from ..simulation import run_data, run_loop

    loop = run_loop(task.run, law=task.law, rate_hz=task.rate_hz, seed=task.point.seed,
                    program_text=task.program_text)
    metrics = analyze_run(run_data(loop), settle_s=task.settle_s)
    wanted = LOOP_FIGURES & set(task.metrics)
    if wanted:
        metrics.update(_loop_figures(task, loop, wanted))
    return pick(metrics, task.metrics)


#: The metrics of the sampled error loop, not of the run's samples (:func:`_loop_figures`).
LOOP_FIGURES = frozenset({'loop_radius', 'gain_margin', 'delayed_gain_margin'})


def _loop_figures(task: PointTask, loop: Any, wanted: AbstractSet[str]) -> dict[str, float]:
    """The ``wanted`` figures of the sampled error loop at home of the run's law and gains
    at its rate: its spectral radius (:func:`~engraver_ros.core.control.
    discrete_loop_radius`, stable below 1) and its gain margin
    (:func:`~engraver_ros.core.control.gain_margin`) as set and with every command
    :data:`~.metrics.LATE_COMMAND_S` late (in whole periods)."""
    from ..core import discrete_loop_radius, gain_margin, home_rod_mass

    mass = home_rod_mass(loop.machine)
    kp, kd = task.run.controller.gains[loop.law]
    dt = 1.0 / task.rate_hz
    out = {}
    if 'loop_radius' in wanted:
        out['loop_radius'] = discrete_loop_radius(loop.law, kp, kd, dt, mass)
    if 'gain_margin' in wanted:
        out['gain_margin'] = gain_margin(loop.law, kp, kd, dt, mass)
    if 'delayed_gain_margin' in wanted:
        out['delayed_gain_margin'] = gain_margin(loop.law, kp, kd, dt, mass,
                                                 delay_steps=late_steps(task.rate_hz))
    return out


def late_steps(rate_hz: float) -> int:
    """:data:`~.metrics.LATE_COMMAND_S` in whole periods at ``rate_hz`` (rounded up)."""
    return math.ceil(LATE_COMMAND_S * rate_hz - 1e-9)


def run_point(task: PointTask) -> dict[str, Any]:
    """The point's result row: its index, values and seed, every kept metric (NaN where
    the run has none, or where it failed), ``status`` (ok or error), ``error`` (the reason,
    '' when ok), ``missing`` (metrics the run has none of), ``wall_s`` (the run and its
    analysis) [s], the package version, the spec's hash and ``worker`` (the Dask worker's
    address)."""
    from ..core import PlantDivergedError, WorkspaceError
    from ..core.cutter import CutAlarm
    from ..core.params import ConfigError

    t0 = time.perf_counter()
    status, error = 'ok', ''
    kept: dict[str, float] = {}
    missing: list[str] = []
    try:
        kept, missing = _analyze(task)
    except (PlantDivergedError, WorkspaceError, CutAlarm, ConfigError, ValueError) as err:
        status, error = 'error', f'{type(err).__name__}: {err}'
    return {**point_row(task, kept, status, error, missing, time.perf_counter() - t0),
            'worker': _worker()}


def _worker() -> str:
    """The Dask worker running this (its address), '' outside one (a process without
    distributed loaded is none: not importing it saves a caller here its 0.5 s)."""
    distributed = sys.modules.get('distributed')
    if distributed is None:
        return ''
    try:
        return str(distributed.get_worker().address)
    except ValueError:  # distributed loaded, but this is not a worker's task
        return ''


def point_row(task: PointTask, kept: dict[str, float], status: str, error: str,
              missing: list[str], wall_s: float) -> dict[str, Any]:
    """A result row (the columns :func:`run_point` lists; a metric not in ``kept`` is NaN)."""
    point = task.point
    return {'point': point.index, **{f'param.{k}': v for k, v in point.values.items()},
            'seed': point.seed, **{f'metric.{k}': kept.get(k, math.nan) for k in task.metrics},
            'status': status, 'error': error, 'missing': ','.join(missing),
            'wall_s': wall_s, 'version': __version__, 'spec_sha256': task.digest}
