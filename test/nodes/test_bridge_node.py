"""The foxglove_bridge node on its own: its parameters, and a bad one's one-line error."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from rosutil import isolated_env, ros_context, unique_domain

from engraver_ros.core.parameter_files import NODE_PARAMETERS
from engraver_ros.nodes.foxglove_bridge import FoxgloveBridge

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.graph
def test_declares_the_table_and_listens_on_127_0_0_1() -> None:
    with ros_context() as (ctx, _):
        node = FoxgloveBridge(context=ctx, parameter_overrides=[Parameter('port', value=0)])
        try:
            assert set(node._parameters) == NODE_PARAMETERS['foxglove_bridge']
            assert node.server.url == f'ws://127.0.0.1:{node.server.port}'
            assert node.server.client_topics.types == {
                '/disturbance/wrench': 'geometry_msgs/msg/WrenchStamped'}
        finally:
            node.close()
            node.destroy_node()


@pytest.mark.graph
def test_a_graph_topic_as_client_topic_is_refused_in_one_line() -> None:
    out = subprocess.run(
        [sys.executable, '-m', 'engraver_ros.nodes.foxglove_bridge', '--ros-args',
         '-p', 'port:=0', '-p', 'client_topics:=[joint_states]'],
        capture_output=True, text=True, timeout=60, env=isolated_env(unique_domain()),
        cwd=REPO)
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr.strip().splitlines()[-1] == (
        'foxglove_bridge.py: error: client topics: joint_states written by the graph itself (a '
        "client may publish pushes, not states, commands, references, sim time or the graph's "
        'reports)')
