"""Test helpers for rclpy: a private Context per test, a bounded spin, unique domain ids."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from engraver_ros.contract import stamp_ns
from engraver_ros.core import load_machine_params
from engraver_ros.launcher.dds import graph_env
from engraver_ros.nodes.qos import DATA_QOS

# the plugin's helpers, for the suite too (spin_until serves the nodes' own deadlines)
from engraver_ros.testing import RosContext, spin_until, unique_domain  # noqa: F401

REPO_CONFIG = Path(__file__).resolve().parent.parent / 'config'


def machine_overrides(**changes: Any) -> list[Parameter]:
    """The ``machine.*`` parameters of config/machine.yaml as node overrides.

    A node refuses to start without every machine value from a file, so a node built in
    a test gets the full machine; ``changes`` replace single fields (``r2_m=0.5``).
    """
    values = {**load_machine_params(REPO_CONFIG / 'machine.yaml').as_parameters(), **changes}
    return [Parameter(f'machine.{name}', value=value) for name, value in values.items()]


def isolated_env(domain: int) -> dict[str, str]:
    """Environment for a subprocess node on its own domain, discovery on this host only."""
    env = graph_env()  # the DDS settings of bringup's nodes
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


@contextmanager
def ros_context(domain: int | None = None) -> Iterator[tuple[Context, SingleThreadedExecutor]]:
    """The plugin's RosContext as (context, executor) on a domain of its own; shut down on
    exit."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ros = RosContext(unique_domain() if domain is None else domain)
    try:
        yield ros.context, ros.executor
    finally:
        ros.close()


def circle_scenario(name: str, duration_s: float, seed: int = 4) -> str:
    """A scenario file's text: the paper's circle (0.1 m, 7 s period, 0.5 m below the base)
    with a uniform random disturbance 0..1000 N along x, held 0.1 s, from ``seed``."""
    return f"""/**:
  ros__parameters:
    scenario:
      name: {name}
      duration_s: {duration_s}
      trajectory:
        type: circle
        radius_m: 0.1
        period_s: 7.0
        center_m: [0.0, 0.0, -0.5]
      disturbance:
        type: uniform_random
        min_n: 0.0
        max_n: 1000.0
        direction: [1.0, 0.0, 0.0]
        hold_s: 0.1
        seed: {seed}
"""


def run_file_text(output_dir: Path, bag_name: str, scenario: str) -> str:
    """The recorder's run parameters for a graph started by hand (as bringup writes them)."""
    return f"""/**:
  ros__parameters:
    output_dir: {output_dir}
    bag_name: {bag_name}
    run:
      law: computed_torque
      scenario: {scenario}
"""


def stop_in_order(procs: dict[str, Any], timeout_s: float = 60.0) -> dict[str, int]:
    """Stop a graph started by hand as bringup does: one node at a time, the plant first
    and the recorder last (SIGINT, then wait); return each node's exit code."""
    import signal

    from engraver_ros.launcher import NODES

    codes = {}
    for name in reversed(NODES):
        procs[name].send_signal(signal.SIGINT)
        codes[name] = procs[name].wait(timeout=timeout_s)
    return codes


def bag_messages(bag: Path, topic: str, by_stamp: bool = True) -> list[Any]:
    """Every message of ``topic`` in the bag, deserialized (rosbags), in header stamp order
    (``by_stamp``) or in bag order."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        assert connections, f'{topic} is not in {bag}'  # rosbags would read every topic
        out = [reader.deserialize(raw, c.msgtype)
               for c, _, raw in reader.messages(connections=connections)]
    return sorted(out, key=lambda m: stamp_ns(m.header.stamp)) if by_stamp else out


def tap_plant(ctx: Any, ex: Any, plant: Node) -> tuple[Node, list[JointState], Any]:
    """A node beside ``plant`` that keeps its joint_states and has a rod_forces/command
    publisher (a stand-in controller); both nodes are added to ``ex``."""
    tap = Node('tap', context=ctx)
    states: list[JointState] = []
    tap.create_subscription(JointState, 'joint_states', states.append, DATA_QOS)
    cmd = tap.create_publisher(JointState, 'rod_forces/command', DATA_QOS)
    ex.add_node(plant)
    ex.add_node(tap)
    return tap, states, cmd


def node_pids(marker: str) -> dict[str, int]:
    """The graph's node processes whose command line holds ``marker``, by node name."""
    pids = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            argv = Path(f'/proc/{entry}/cmdline').read_bytes().decode().split('\0')
        except OSError:
            continue
        if marker in argv and '-m' in argv:
            module = argv[argv.index('-m') + 1]
            if module.startswith('engraver_ros.nodes.'):
                pids[module.rsplit('.', 1)[1]] = int(entry)
    return pids


def children(pid: int) -> list[int]:
    """The pids of the processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError):
                continue
            if ppid == pid:
                out.append(int(entry.name))
    return out


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``, children first (Linux /proc)."""
    out, frontier = [], [pid]
    while frontier:
        found = children(frontier.pop(0))
        out += found
        frontier += found
    return out


def alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (and is not a zombie)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'
