"""Sweeps and Monte Carlo studies on Dask (`engraver sweep`): many one-process runs.

- ``spec``: the spec file, read strictly (errors with file and line).
- ``points``: the points (grid, zip, random samples, seeds; one SeedSequence), each
  checked as a parameter file before any runs.
- ``run``: one point on a worker: the loop (:mod:`engraver_ros.simulation`) and its metrics.
- ``metrics``: the metrics a sweep may keep (names, units, where analyze has them).
- ``results``: the sweep's folder, the Parquet and CSV table kept as rows finish.
- ``engine``: the Dask client (a local cluster, or a scheduler's address) and the run.
"""

from .engine import SweepResult, run_sweep
from .metrics import METRICS
from .spec import SweepError, SweepSpec, load_spec

__all__ = ['METRICS', 'SweepError', 'SweepResult', 'SweepSpec', 'load_spec', 'run_sweep']
