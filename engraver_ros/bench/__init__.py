"""``engraver bench``: what the emulator costs, and the platform's floor under it.

- ``core``: the numerical core in one process (plant steps, laws, IK, planning, the cut).
- ``graph``: the six-process node graph, lockstep and realtime, against the graph's targets.
- ``echo``: the floor: a JointState echo between two rclpy processes
  (``python -m engraver_ros.bench.echo``; not imported here, so that ``-m`` runs it clean).
"""

from .core import print_benchmark, run_benchmark
from .graph import GRAPH_TARGETS, graph_verdicts, print_graph_benchmark, run_graph_benchmark

__all__ = ['GRAPH_TARGETS', 'graph_verdicts', 'print_benchmark', 'print_graph_benchmark',
           'run_benchmark', 'run_graph_benchmark']
