"""Every option of a bringup, in one frozen dataclass: its default, unit, meaning and check.

``engraver bringup`` builds it from its arguments (:meth:`BringupOptions.from_namespace`),
``engraver_run`` (the pytest plugin), the study and the benchmark from keywords; nothing
else lists the options.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, TextIO

from ..core.parameter_files import REPLACEABLE

__all__ = ['DEFAULTS', 'DEFAULT_RT_PRIORITY', 'BringupOptions']

#: Default SCHED_FIFO priority of the realtime loop: 0, normal scheduling. 50 (what
#: ros2_control's controller manager asks for) helps while the machine can carry the loop,
#: but on an overloaded one it starves the reference chain (see docs/graph.md).
DEFAULT_RT_PRIORITY = 0


@dataclass(frozen=True)
class BringupOptions:
    """What a bringup runs, and how (every field optional).

    Raises:
        ValueError: ``rt_priority`` is outside 0..99, ``replace`` names a node that cannot
            be replaced, or a user node's command line is not a non-empty list of strings.
    """

    #: parameter files, classified by their keys' namespaces
    #: (``core.parameter_files.resolve_run_files``): machine.*, controller.*, scenario.*;
    #: other keys go to their nodes. A class no file holds gets its default file:
    #: machine.yaml, ``<law>.yaml`` (else computed_torque.yaml), paper_simulation.yaml.
    params_files: Sequence[str | Path] = ()
    #: scenario parameter file (a name in the config folder, or a path)
    scenario: str | None = None
    #: override the files' ``controller.law``
    law: str | None = None
    #: machine parameter file
    machine: str | None = None
    #: loop rate [Hz]
    rate_hz: float = 1000.0
    #: one of :data:`engraver_ros.contract.MODES`
    mode: str = 'lockstep'
    #: override the random disturbance's seed
    seed: int | None = None
    #: folder of the bags (the nodes' logs go to ``<output_dir>/.logs/<name>``)
    output_dir: str | Path = 'bags'
    #: a key of :data:`engraver_ros.bag.STORAGES`
    storage: str = 'mcap'
    #: the bag's folder name (default ``<UTC time>_<law>_<scenario>``)
    name: str | None = None
    #: wall-time bound of the run [s] (default 60 s + 20x the scenario's duration)
    timeout_s: float | None = None
    #: stream of the progress bar and the notes (None: quiet); default this process's stderr
    progress: TextIO | None = field(default_factory=lambda: sys.stderr)
    #: more command-line arguments per node name
    extra: Mapping[str, Sequence[str]] = field(default_factory=dict)
    #: require one state and one command per plant step in the bag (None: in lockstep; in
    #: realtime a late command may miss its step)
    check_counts: bool | None = None
    #: realtime only: SCHED_FIFO priority (1-99) of the plant and the controller where the
    #: system permits it (0: normal scheduling); a note goes to ``progress`` when it is not
    rt_priority: int = DEFAULT_RT_PRIORITY
    #: a part program (a path, or a name in config/programs) to run instead of the
    #: scenario's trajectory: the scenario file defaults to program.yaml, and the run ends
    #: with the program (its planned end plus the settling time)
    program: str | None = None
    #: override the machine file's ``machine.kinematics`` (head_only or tcp) for every node
    kinematics: str | None = None
    #: the package's nodes (those not replaced) in one process on one executor
    #: (:mod:`engraver_ros.nodes.composed`): the same arguments per node, the same topics
    #: and bag (no niceness or SCHED_FIFO); the user's nodes stay processes of their own
    composed: bool = False
    #: nodes of :data:`REPLACEABLE` not to start: the graph waits for a node of the user's
    #: on the same topics and domain instead (lockstep waits as for its own: never a
    #: substituted value; the plant's liveness bound ends a run whose replacement never
    #: answers). The bag's custom_data ``replaced`` names them; with the controller
    #: replaced, its ``law`` is ``replaced``. Repeats are dropped.
    replace: Sequence[str] = ()
    #: command lines of the user's own nodes, started as processes in the run's
    #: environment (its domain) with the graph, logged to ``user_<i>.log`` beside the
    #: nodes' logs, stopped with it; one that exits early fails the run
    user_nodes: Sequence[Sequence[str]] = ()
    #: the ROS domain of the run (None: ROS_DOMAIN_ID if set, else the first domain no
    #: other bringup of this machine holds)
    domain_id: int | None = None
    #: also start the Foxglove bridge (:mod:`engraver_ros.nodes.foxglove_bridge`), a
    #: process of its own beside the nodes: the run live in the Foxglove app
    view: bool = False
    #: the address the bridge listens on (another than 127.0.0.1 is warned of: anyone
    #: who reaches it can watch, set parameters and push)
    view_host: str = '127.0.0.1'
    #: the bridge's TCP port (0: any free one, named in its log)
    view_port: int = 8765
    #: with ``view``: the plant takes its first step only once a Foxglove client reads a
    #: topic of the graph through the bridge (the app sees the run from its start); the
    #: wait is not bounded by ``timeout_s``
    view_wait: bool = False

    def __post_init__(self) -> None:
        if not 0 <= self.rt_priority <= 99:
            raise ValueError(f'rt_priority must be 0..99, got {self.rt_priority}')
        replace = tuple(dict.fromkeys(self.replace))
        unknown = [n for n in replace if n not in REPLACEABLE]
        if unknown:
            raise ValueError(f'replace: {", ".join(unknown)} cannot be replaced (replaceable: '
                             f'{", ".join(REPLACEABLE)})')
        if not 0 <= self.view_port <= 65535:
            raise ValueError(f'view_port must be 0..65535, got {self.view_port}')
        if not self.view_host:
            raise ValueError('view_host must name an address, got an empty string')
        if self.view_wait and not self.view:
            raise ValueError('view_wait needs view: it waits for a Foxglove client of the '
                             'bridge that view starts')
        for i, argv in enumerate(self.user_nodes):
            if not argv or not all(isinstance(a, str) for a in argv):
                raise ValueError(f'user_nodes[{i}]: a command line is a non-empty list of '
                                 f'strings, got {argv!r}')
        object.__setattr__(self, 'params_files', tuple(str(f) for f in self.params_files))
        object.__setattr__(self, 'replace', replace)
        object.__setattr__(self, 'user_nodes', tuple(tuple(a) for a in self.user_nodes))

    @classmethod
    def from_namespace(cls, namespace: Any, **overrides: Any) -> BringupOptions:
        """The options an argparse Namespace gives by field name (an attribute that is None
        was not given: the field's default), then ``overrides``."""
        names = {f.name for f in fields(cls)}
        given = {k: v for k, v in vars(namespace).items() if k in names and v is not None}
        return cls(**{**given, **overrides})


#: Every option at its default (the command line's defaults come from here).
DEFAULTS = BringupOptions(progress=None)
