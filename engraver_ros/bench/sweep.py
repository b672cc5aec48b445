"""Benchmark of the sweeps: points per second on one and two Dask workers, and the cost a
sweep adds to each run (``engraver bench --sweep``).

The points are runs of the paper's line with a push (``experiment_1kN.yaml``, 5.5 s as
in the shipped robustness sweep; a grid of push levels). "Points per second" counts from
the first submission to the last row (the cluster's start and its workers' imports are
not a point's cost); the overhead per run compares a one-worker sweep's time per point
with the same points run bare in this process (the loop and its metrics: no Dask, no
table).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

__all__ = ['print_sweep_benchmark', 'run_sweep_benchmark']

SPEC = """name: bench
base:
  scenario: experiment_1kN.yaml
  law: computed_torque
seed: 1
grid:
  scenario.duration_s: [{duration_s}]
  scenario.disturbance.start_s: [0.2]
  scenario.disturbance.magnitude_n: {levels}
metrics: [tip_error_max_m, peak_deviation_m, recovery_time_s]
settle_s: 0.5
"""


def _spec(folder: Path, points: int, duration_s: float) -> Path:
    levels = [float(100 * i) for i in range(points)]
    path = folder / 'bench.yaml'
    path.write_text(SPEC.format(duration_s=duration_s, levels=levels))
    return path


def _bare_s(spec_path: Path, folder: Path) -> float:
    """The points run one after the other in this process, the loop and its metrics [s]."""
    from ..sweeps.points import check_points, expand
    from ..sweeps.run import PointTask, run_point, warm_up
    from ..sweeps.spec import load_spec

    spec = load_spec(spec_path)
    points = expand(spec, 1)
    checked = check_points(spec, points, folder / 'bare_points')
    warm_up()  # the imports, as the workers have them before their first point
    t0 = time.perf_counter()
    for p, r in checked:
        run_point(PointTask.of(spec, p, r))
    return time.perf_counter() - t0


def run_sweep_benchmark(points: int = 8, duration_s: float = 5.5,
                        repeats: int = 3) -> dict[str, float]:
    """The sweep's figures: points per second on one and two workers (median of
    ``repeats``) and their ratio, the bare time per point and the sweep's overhead on it."""
    from ..sweeps.engine import run_sweep

    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix='engraver_bench_sweep_') as tmp:
        folder = Path(tmp)
        spec = _spec(folder, points, duration_s)
        rates: dict[int, list[float]] = {1: [], 2: []}
        per_point: list[float] = []
        bare: list[float] = []
        for r in range(repeats):
            bare.append(_bare_s(spec, folder) / points)
            for workers in (1, 2):
                result = run_sweep(spec, out=folder / f'w{workers}_{r}', workers=workers,
                                   progress=None)
                rates[workers].append(points / result.run_s)
                if workers == 1:
                    per_point.append(result.run_s / points)
        figures['sweep_points'] = float(points)
        figures['sweep_run_s'] = duration_s
        for workers, values in rates.items():
            figures[f'sweep_points_per_s_{workers}w'] = statistics.median(values)
        figures['sweep_two_worker_speedup'] = statistics.median(
            two / one for one, two in zip(rates[1], rates[2], strict=True))
        figures['sweep_bare_point_s'] = statistics.median(bare)
        figures['sweep_overhead_pct'] = 100.0 * statistics.median(
            s / b - 1.0 for s, b in zip(per_point, bare, strict=True))
    return figures


def print_sweep_benchmark(figures: dict[str, float]) -> None:
    """Print the figures, with the targets beside them."""
    labels = {
        'sweep_points': 'points per sweep [-]',
        'sweep_run_s': 'simulated time per point [s]',
        'sweep_points_per_s_1w': 'points per second, 1 worker, median [1/s]',
        'sweep_points_per_s_2w': 'points per second, 2 workers, median [1/s]',
        'sweep_two_worker_speedup': '2 workers / 1 worker, median of pairs [-]',
        'sweep_bare_point_s': 'bare run + metrics per point, median [s]',
        'sweep_overhead_pct': "sweep's overhead per run, 1 worker, median [%]",
    }
    for key, value in figures.items():
        print(f'{labels.get(key, key):<48} {value:12.3f}')
    speedup, overhead = figures['sweep_two_worker_speedup'], figures['sweep_overhead_pct']
    print(f'target: 2 workers >= 1.8x one: {"met" if speedup >= 1.8 else "NOT met"} '
          f'({speedup:.2f}x); overhead <= 5 %: {"met" if overhead <= 5.0 else "NOT met"} '
          f'({overhead:.1f} %)')
