"""composed: the graph's nodes in one process, on one executor (``bringup --composed``).

ROS 2 composition in rclpy's terms: the same node classes, each with its own command-line
arguments (``Node(cli_args=...)``: its parameter files and ``-p`` values, as its own
process would get them), sharing one rclpy context, hence one DDS participant, and one
EventsExecutor. The topics, the QoS, the lockstep protocol and the bag are those of six
processes; what goes is the per-process cost: the DDS traffic between the nodes stays
inside the process (Fast DDS's intra-process delivery), and there is one executor to wake.

Usage: ``python -m engraver_ros.nodes.composed NODE_ARGS.json``, the file mapping each node
name to its ROS arguments (``["--ros-args", "--params-file", ...]``), as bringup writes it:
the six, or those a run does not replace (the user's own nodes run as processes beside).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

from rclpy.node import Node

from .bag_recorder import BagRecorder
from .controller import Controller
from .inverse_kinematics import InverseKinematics
from .parameters import check_params_files
from .plant_simulator import PlantSimulator
from .runner import run_nodes
from .sensor_node import SensorNode
from .trajectory_generator import TrajectoryGenerator

__all__ = ['COMPOSED_ORDER', 'main']

#: The nodes in the order they are built and drained: the recorder last, so that it
#: drains what the sensors publish while they drain.
COMPOSED_ORDER: tuple[tuple[str, Callable[..., Node]], ...] = (
    ('trajectory_generator', TrajectoryGenerator),
    ('inverse_kinematics', InverseKinematics),
    ('controller', Controller),
    ('plant_simulator', PlantSimulator),
    ('sensor_node', SensorNode),
    ('bag_recorder', BagRecorder),
)


def load_node_args(path: str | Path) -> dict[str, list[str]]:
    """Each node's ROS arguments from the JSON file bringup writes, in COMPOSED_ORDER: the
    six, or those of them a run does not replace with the user's own.

    Raises:
        ValueError: the file is missing or not JSON, names a node not of COMPOSED_ORDER or
            none, or gives one a value that is not a list of strings.
    """
    try:
        data: Any = json.loads(Path(path).read_text(encoding='utf-8'))
    except (OSError, ValueError) as err:
        raise ValueError(f'{path}: cannot read the node arguments: {err}') from err
    names = [name for name, _ in COMPOSED_ORDER]
    if not isinstance(data, dict) or not data or not set(data) <= set(names) or not all(
            isinstance(v, list) and all(isinstance(a, str) for a in v) for v in data.values()):
        raise ValueError(f'{path}: expected a list of ROS arguments for each of some of '
                         f'{names}')
    return {name: list(data[name]) for name in names if name in data}


def main(args: Sequence[str] | None = None) -> int:
    """Run the nodes in this process until a stop signal (exit 2 on bad input)."""
    argv = list(sys.argv if args is None else args)
    if len(argv) != 2:
        print('composed: error: usage: python -m engraver_ros.nodes.composed NODE_ARGS.json',
              file=sys.stderr)
        return 2
    try:
        node_args = load_node_args(argv[1])
        for name, ros_args in node_args.items():
            check_params_files([name, *ros_args])
    except ValueError as err:  # ConfigError is a ValueError
        print(f'composed: error: {err}', file=sys.stderr)
        return 2
    makers = []
    for name, cls in COMPOSED_ORDER:
        if name not in node_args:  # replaced: the user's node runs apart
            continue
        extra: dict[str, Any] = {'cli_args': node_args[name]}
        if cls is BagRecorder:
            extra['process_args'] = [name]
        makers.append(partial(cls, **extra))
    return run_nodes(makers, [argv[0]], exits=args is None)


if __name__ == '__main__':
    sys.exit(main())
