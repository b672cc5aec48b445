"""``engraver bringup``: the node graph as separate processes, run, stopped and checked.

- ``options``: BringupOptions, every option of a run (default, unit, meaning, checks).
- ``bringup``: bringup() in its phases, BringupResult.
- ``commands``: each node's command line and parameter files, the run's length, checks.
- ``processes``: start, scheduling (niceness, SCHED_FIFO), ordered stop, deaths, CPU times.
- ``domains``: the run's ROS domain (DomainLock).
- ``monitor``: the run followed on /diagnostics, the plant's release, the progress bar.
- ``signals``: SIGINT and SIGTERM during a run.
- ``dds``: the DDS environment of every process of the graph.
- ``errors``: BringupError, BringupInterrupted.
"""

from .bringup import BringupResult, bringup
from .commands import BRINGUP_SETS, NODES, check_sensor_rate, node_commands, run_duration_s
from .domains import AUTO_DOMAINS, DomainLock
from .errors import BringupError, BringupInterrupted
from .options import DEFAULTS, BringupOptions
from .processes import fifo_permitted

__all__ = ['AUTO_DOMAINS', 'BRINGUP_SETS', 'DEFAULTS', 'NODES', 'BringupError',
           'BringupInterrupted', 'BringupOptions', 'BringupResult', 'DomainLock', 'bringup',
           'check_sensor_rate', 'fifo_permitted', 'node_commands', 'run_duration_s']
