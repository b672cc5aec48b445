"""A sweep on Dask: each point's one-process loop on a worker, the rows kept as they finish.

Without a scheduler address the sweep starts a local cluster itself (one single-threaded
worker process per core, on 127.0.0.1, no dashboard) and closes it at the end; with one
(``tcp://host:8786``) it runs on that cluster, whose workers need this package installed
(docs/sweeps.md). The client keeps the table: a point's row is written when it finishes,
a rerun skips the rows there, Ctrl-C cancels what is left and keeps what is done.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from ..core.parameter_files import RunFiles
from .points import Point, check_points, expand
from .results import ResultTable, open_folder
from .run import PointTask, point_row, run_point, warm_up
from .spec import SweepError, SweepSpec, load_spec

__all__ = ['WORKERS_TIMEOUT_S', 'SweepResult', 'run_sweep']

#: How long a scheduler may have no worker before the sweep gives up [s].
WORKERS_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did."""

    folder: Path
    points: int
    """Points of the sweep."""
    ran: int
    """Points run by this call (the others had rows already)."""
    errors: int
    """Rows with status error (this call's and earlier ones)."""
    wall_s: float
    """The whole call, the cluster's start and the checks included [s]."""
    run_s: float
    """From the first point's submission to the last row [s] (0: nothing ran)."""
    workers: int
    """Workers that ran this call's points."""
    first_error: str
    """The first failed row's reason ('' when none failed)."""
    spec: SweepSpec
    """The spec, as read."""
    checked: tuple[tuple[Point, RunFiles], ...]
    """Every point with its resolved run files (:func:`~.points.check_points`)."""


@contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A Dask client: of a local cluster started here (closed after), or of ``scheduler``."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout='20s')
        except (OSError, TimeoutError) as err:
            raise SweepError(f'--scheduler {scheduler}: no Dask scheduler answers there '
                             f'({err})') from err
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                           processes=True, host='127.0.0.1', dashboard_address=None,
                           silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _lost(task: PointTask, err: BaseException) -> dict[str, Any]:
    """The row of a point whose worker gave no row (it died, or the task failed)."""
    return {**point_row(task, {}, 'error',
                        f'{type(err).__name__}: {err} (no row from the worker)', [],
                        float('nan')), 'worker': ''}


def _progress(total: int, done: int, stream: TextIO | None) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit='run', file=stream or sys.stderr,
                disable=stream is None, dynamic_ncols=True, smoothing=0.1)


def _run(client: Any, tasks: list[PointTask], table: ResultTable, bar: Any) -> None:
    from distributed import as_completed

    futures = {client.submit(run_point, task, key=f'point-{task.digest[:12]}-{task.point.index}',
                             pure=False): task for task in tasks}
    try:
        for future in as_completed(futures):
            task = futures[future]
            try:
                row = future.result()
            except Exception as err:  # the worker died or the task raised: a row says so
                row = _lost(task, err)
            table.add(row)
            bar.update(1)
    except BaseException:
        client.cancel(list(futures))
        raise


def run_sweep(spec_path: str | Path, *, out: str | Path | None = None,
              scheduler: str | None = None, workers: int | None = None,
              progress: TextIO | None = sys.stderr) -> SweepResult:
    """Run (or resume) the sweep of a spec file.

    Args:
        spec_path: The spec (:func:`~.spec.load_spec`).
        out: The sweep's folder (default ``bags/sweep_<name>``).
        scheduler: A Dask scheduler's address (None: a local cluster of ``workers``).
        workers: Worker processes of the local cluster (None: one per core).
        progress: Where the progress bar goes (None: none).

    Raises:
        SweepError: the spec, a point's value, or the folder is refused (before any point
            runs), or the scheduler does not answer.
        KeyboardInterrupt: Ctrl-C (the rows done are kept).
    """
    t0 = time.perf_counter()
    spec = load_spec(spec_path)
    if workers is not None and workers < 1:
        raise SweepError(f'--workers must be >= 1, got {workers}')
    if workers is not None and scheduler is not None:
        raise SweepError('--workers sizes the local cluster: not with --scheduler')
    folder = Path(out) if out is not None else Path('bags') / f'sweep_{spec.name}'
    entropy = open_folder(folder, spec)
    points = expand(spec, entropy)
    checked = check_points(spec, points, folder / 'points')
    table = ResultTable(folder)
    done = table.done
    tasks = [PointTask.of(spec, p, r) for p, r in checked if p.index not in done]
    n_workers, run_s = 0, 0.0
    if tasks:
        with _client(scheduler, workers) as client, \
                _progress(len(points), len(points) - len(tasks), progress) as bar:
            try:
                client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
            except TimeoutError as err:
                raise SweepError(f'the Dask scheduler has no worker after '
                                 f'{WORKERS_TIMEOUT_S:g} s: start `dask worker` processes '
                                 'for it (docs/sweeps.md)') from err
            client.run(warm_up)
            t_run = time.perf_counter()
            _run(client, tasks, table, bar)
            run_s = time.perf_counter() - t_run
            n_workers = len({r.get('worker') for r in table.rows[-len(tasks):]})
    errors = [r for r in table.rows if r['status'] != 'ok']
    return SweepResult(folder, len(points), len(tasks), len(errors),
                       time.perf_counter() - t0, run_s, n_workers,
                       errors[0]['error'] if errors else '', spec, tuple(checked))
