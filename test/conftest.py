"""Shared fixtures: machine descriptions and a pose grid covering the workspace."""

from __future__ import annotations

import itertools
import os

from engraver_ros.launcher.dds import graph_env

# The DDS settings of bringup's nodes in this process too (UDP on loopback: shared memory
# can stall for good towards a process that pauses a second; a 0.1 s heartbeat; synchronous
# publication); read when the first participant is made, so before any test imports rclpy.
os.environ.update(graph_env())

import numpy as np
import pytest

from engraver_ros.core import Kinematics, MachineParams


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line('markers', 'graph: runs ROS 2 nodes, in the test process or as '
                            'processes (-m "not graph": the unit tests alone)')
    config.addinivalue_line('markers', 'realtime: the nodes on the wall clock (mode realtime)')
    config.addinivalue_line('markers', 'slow: seconds of wall time without ROS 2 (processes, '
                            'a Dask cluster): its file is handed out with the graph files')
    config.addinivalue_line('markers', 'alone: needs the machine to itself (an in-process '
                            'realtime graph, whose one executor a loaded machine starves): '
                            'make test runs these after the others, one at a time')


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files that run graphs (or slow tests) first, each file's tests in their order:
    pytest-xdist hands the files out in this order, and a long file handed out last would
    keep one worker busy after the others have ended."""
    long_files = {item.path for item in items
                  if item.get_closest_marker('graph') or item.get_closest_marker('slow')}
    items.sort(key=lambda item: item.path not in long_files)


@pytest.fixture(scope='session')
def params() -> MachineParams:
    """The default machine (config/machine.yaml's values)."""
    return MachineParams()


@pytest.fixture(scope='session')
def rich_params() -> MachineParams:
    """A machine with every optional body present and unequal inertias, so no term is zero."""
    return MachineParams(chain_mass_kg=6.0, payload_mass_kg=2.5,
                         platform_inertia_kg_m2=(0.7, 0.5, 1.1),
                         chain_inertia_kg_m2=(0.06, 0.04, 0.02))


def workspace_grid(params: MachineParams) -> list[np.ndarray]:
    """Poses on a 7 x 7 x 6 grid over the tilt and extension ranges, kept if inside."""
    kin = Kinematics(params)
    tilt = 0.9 * params.tilt_max_rad
    poses = []
    for a, b, z in itertools.product(np.linspace(-tilt, tilt, 7), np.linspace(-tilt, tilt, 7),
                                     np.linspace(params.zp_min_m, params.zp_max_m, 6)):
        pose = np.array([a, b, z])
        if kin.workspace_violation(pose) is None:
            poses.append(pose)
    return poses


@pytest.fixture(scope='session')
def grid(params: MachineParams) -> list[np.ndarray]:
    """Workspace poses of the default machine (at least 40 of them)."""
    poses = workspace_grid(params)
    assert len(poses) >= 40
    return poses
