"""The composed process' node list: the six, or those a run does not replace."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from engraver_ros.nodes.composed import COMPOSED_ORDER, load_node_args


def write(tmp_path: Path, data: object) -> Path:
    path = tmp_path / 'composed_nodes.json'
    path.write_text(json.dumps(data), encoding='utf-8')
    return path


def test_the_nodes_not_replaced_are_built_in_the_composed_order(tmp_path: Path) -> None:
    given = {'bag_recorder': ['--ros-args'], 'plant_simulator': ['--ros-args', '-p', 'a:=1'],
             'trajectory_generator': []}
    args = load_node_args(write(tmp_path, given))
    order = [name for name, _ in COMPOSED_ORDER]
    assert list(args) == sorted(given, key=order.index)
    assert args == given


@pytest.mark.parametrize('data', [{}, {'my_controller': []}, {'controller': '--ros-args'},
                                  {'controller': [1]}, ['controller']])
def test_a_bad_node_list_is_refused_naming_the_nodes(tmp_path: Path, data: object) -> None:
    with pytest.raises(ValueError, match='expected a list of ROS arguments for each of some '
                                         r"of \['trajectory_generator'"):
        load_node_args(write(tmp_path, data))


def test_a_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='cannot read the node arguments'):
        load_node_args(tmp_path / 'none.json')
