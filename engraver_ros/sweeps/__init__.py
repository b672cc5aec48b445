"""Sweeps and Monte Carlo studies on Dask (`engraver sweep`): many one-process runs.

The map (nothing is imported here: the `engraver` command loads the part it runs):

- ``spec``: the spec file, read strictly (errors with file and line): ``load_spec``,
  ``SweepSpec``, ``SweepError``.
- ``points``: the points (grid, zip, random samples, seeds; one SeedSequence), each
  checked as a parameter file before any runs.
- ``run``: one point on a worker: the loop (:mod:`engraver_ros.simulation`) and its metrics.
- ``metrics``: the metrics a sweep may keep (``METRICS``: names, units, where analyze has
  them).
- ``results``: the sweep's folder, the Parquet and CSV table kept as rows finish.
- ``engine``: ``run_sweep``: the Dask client (a local cluster, or a scheduler) and the run.
- ``graph``: points run again through the six-node graph, checked bit for bit.
- ``report``: ``sweep_report``: figures and a markdown table of a sweep's folder.
- ``command``: the `engraver sweep` subcommand.
"""
