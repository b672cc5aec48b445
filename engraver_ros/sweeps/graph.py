"""A sweep's points run again through the six-node graph, each checked equal to its loop.

``engraver sweep --graph K`` takes K points spread over the sweep (the first, the last and
evenly between), runs each with `engraver bringup` (the same base files, the point's
parameter file, its seed; lockstep, six processes) and compares the bag's samples with the
one-process loop's, bit for bit: any difference is a failure that names the point, the
signal and the first sample that differs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .points import Point, point_path
from .run import program_text
from .spec import SweepSpec

__all__ = ['GraphCheck', 'check_in_graph', 'compare_with_loop', 'spread']

#: The samples compared (RunData's arrays).
SIGNALS = ('time_s', 'tip_reference', 'tip', 'rod_forces', 'rod_lengths', 'gantry',
           'gantry_forces', 'disturbance_force', 'cutting_force')


@dataclass(frozen=True)
class GraphCheck:
    """One point through the graph against its loop."""

    point: int
    bag: Path
    equal: bool
    differences: tuple[str, ...]
    """Each signal that differs: its name, the first sample and both values."""


def spread(count: int, total: int) -> list[int]:
    """``count`` indices of ``range(total)``, the first and the last included, evenly."""
    if count <= 0 or total == 0:
        return []
    return sorted({round(float(i)) for i in np.linspace(0, total - 1, min(count, total))})


def _differences(graph: Any, loop: Any) -> list[str]:
    out = []
    for name in SIGNALS:
        a, b = getattr(graph, name), getattr(loop, name)
        if a is None and b is None:
            continue
        if a is None or b is None or np.shape(a) != np.shape(b):
            out.append(f'{name}: shapes {np.shape(a)} (graph) and {np.shape(b)} (loop)')
            continue
        same = np.asarray(a).view(np.uint64) == np.asarray(b).view(np.uint64)
        if not same.all():
            k = int(np.flatnonzero(~same.reshape(len(a), -1).all(axis=1))[0])
            out.append(f'{name}: first differs at sample {k}: {a[k]!r} (graph), {b[k]!r} (loop)')
    return out


def check_in_graph(spec: SweepSpec, checked: Sequence[tuple[Point, Any]], points: Path,
                   folder: Path) -> list[GraphCheck]:
    """Run each checked point (:func:`~.points.check_points`, its parameter file in
    ``points``) through the graph (bags in ``folder``) and against its loop.

    Raises:
        BringupError: a graph run failed (its report says why).
    """
    from ..launcher import BringupOptions, bringup

    checks = []
    for point, run in checked:
        params = point_path(points, point)
        result = bringup(BringupOptions(
            params_files=[*spec.params_files, str(params)], scenario=spec.scenario,
            program=spec.program, law=spec.law, machine=spec.machine, rate_hz=spec.rate_hz,
            seed=point.seed,
            output_dir=folder, name=f'point_{point.index:05d}', progress=None))
        checks.append(compare_with_loop(spec, point, run, Path(result.bag_path)))
    return checks


def compare_with_loop(spec: SweepSpec, point: Point, run: Any, bag: Path) -> GraphCheck:
    """The graph's ``bag`` of a checked point against the point's one-process loop."""
    from ..analysis.series import load_run
    from ..simulation import run_data, run_loop

    loop = run_data(run_loop(run, law=spec.law, rate_hz=spec.rate_hz, seed=point.seed,
                             program_text=program_text(run)))
    diffs = _differences(load_run(bag), loop)
    return GraphCheck(point.index, bag, not diffs, tuple(diffs))
