"""The studies of docs/results.md.

- ``paper``: the paper's study through the node graph (``engraver study paper``, ``make
  paper``): its runs, the stability and stiffness tables, the results document.
- ``machine``: section 4, the 5-axis runs (``python -m engraver_ros.studies.machine``).
- ``engraving``: section 5, the engraving runs (``python -m engraver_ros.studies.engraving``).
- ``gains``: section 3c, computed torque's default gains chosen from the gain sweep
  (``config/sweeps/ct_gains.yaml``): the rule, the table, the heat map.

``machine``, ``engraving`` and ``gains`` are not imported here, so that ``-m`` runs them clean.
"""

from .paper import (
    StudyRun,
    experiment_stiffness,
    paper_runs,
    run_study,
    stability_table,
    write_results,
)

__all__ = ['StudyRun', 'experiment_stiffness', 'paper_runs', 'run_study', 'stability_table',
           'write_results']
