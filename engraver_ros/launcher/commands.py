"""What each node of a bringup is started with: its command line and parameter files,
and the run's length and checks made before any node starts."""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..core import ConfigError
from ..core.parameter_files import RunFiles, write_parameter_file
from ..core.sensors import decimation

__all__ = ['BRIDGE', 'BRINGUP_SETS', 'NODES', 'SHALLOW_LEAD_STEPS', 'bridge_command',
           'check_sensor_rate', 'composed_command', 'kinematics_parameter_file', 'law_gains',
           'node_commands', 'run_duration_s', 'run_parameters']

#: The executables in start order (the plant last: it owns sim time).
NODES = ('bag_recorder', 'sensor_node', 'controller', 'inverse_kinematics',
         'trajectory_generator', 'plant_simulator')

#: The Foxglove bridge's executable (``--view``): a process beside the nodes, off the loop.
BRIDGE = 'foxglove_bridge'


#: Parameters bringup sets on the command line of the nodes (after the files, so they
#: would silently win over a file): a file setting one is an error naming the option.
BRINGUP_SETS: dict[str, str] = {
    'rate_hz': '--rate-hz', 'mode': '--mode',
    'wait_for_subscribers': 'engraver bringup (the graph it starts)',
    'wait_for_command_subscribers': 'engraver bringup (the graph it starts)',
    'wait_for_reference': 'engraver bringup (the graph it starts)',
    'exit_when_finished': 'engraver bringup (it stops the graph in order)',
    'hold_start': 'engraver bringup (it releases the plant once the references are out)',
    'wait_for_readers': 'engraver bringup (the graph it starts)',
    'wait_for_status_readers': 'engraver bringup (the graph it starts)',
    'wait_for_data_readers': 'engraver bringup (the graph it starts)',
    'use_sim_time': 'engraver bringup (the recorder stamps in sim time)',
    'output_dir': '--output-dir', 'bag_name': '--name', 'storage': '--storage',
    'run.law': 'engraver bringup (--law and the files)', 'run.scenario': 'engraver bringup',
    'run.seed': 'engraver bringup (--seed and the files)',
    'run.gains_json': 'engraver bringup (the files)',
    'run.replaced': 'engraver bringup (--replace)',
}


#: The trajectory generator's lead with a user's controller or IK in the loop (lockstep):
#: a reader of rclpy's default depth (10) holds every reference in flight (at most
#: lead + 1), where the default lead of 200 comes in batches of 100 that overflow it.
SHALLOW_LEAD_STEPS = 6


def kinematics_parameter_file(kinematics: str) -> Path:
    """A temporary parameter file setting ``machine.kinematics`` for every node (the
    caller removes it)."""
    return write_parameter_file(
        {'/**': {'ros__parameters': {'machine': {'kinematics': kinematics}}}},
        'engraver_kinematics_')


def run_duration_s(run: RunFiles, rate_hz: float) -> float:
    """The run's length [s]: the scenario's, or for a program with 0 its planned end (the
    program is read and planned here, so a bad one fails before any node starts).

    Raises:
        ValueError: the program is wrong (ProgramError, PlanError: file and line).
    """
    scen = run.scenario
    if not scen.is_program:
        return scen.duration_s
    from ..nc.run import load_program_run

    planned = load_program_run(scen.trajectory, run.machine, rate_hz,
                               mode=run.machine.kinematics)
    return scen.duration_s if scen.duration_s > 0 else planned.end_s


def check_sensor_rate(run: RunFiles, rate_hz: float) -> None:
    """Refuse a ``sensors.rate_hz`` of the files that does not divide ``rate_hz``.

    0 (the default) is every plant sample, whatever the rate.

    Raises:
        ConfigError: the two rates, named, do not fit.
    """
    sensor = run.node_value('sensor_node', 'sensors.rate_hz', 0.0)
    if isinstance(sensor, (int, float)) and sensor > 0:
        try:
            decimation(rate_hz, float(sensor))
        except ValueError as err:
            raise ConfigError(f'sensors.rate_hz ({float(sensor):g} Hz) does not fit rate_hz '
                              f'({rate_hz:g} Hz, --rate-hz): {err}') from err


def node_commands(files: list[Path], run_file: Path, law: str | None, rate_hz: float,
                  mode: str, seed: int | None, python: str = sys.executable,
                  extra: Mapping[str, Sequence[str]] | None = None,
                  replace: Sequence[str] = (),
                  lead_steps: int | None = None) -> dict[str, list[str]]:
    """The command line of each node, as a user would type it in its own terminal (none
    for the nodes in ``replace``; ``lead_steps``: the trajectory generator's, if set)."""
    commands = {}
    for name in NODES:
        if name in replace:
            continue
        cmd = [python, '-m', f'engraver_ros.nodes.{name}', '--ros-args']
        for f in files:
            cmd += ['--params-file', str(f)]
        cmd += ['-p', f'rate_hz:={rate_hz!r}', '-p', f'mode:={mode}']
        if name == 'controller' and law is not None:
            cmd += ['-p', f'controller.law:={law}']
        if name == 'trajectory_generator':
            # its references go out live, not as history: to the IK (or its replacement),
            # the sensor node (unless replaced: a user's may not read them), the recorder
            readers = 2 + ('sensor_node' not in replace)
            # nc/status (a program's) to the plant and the recorder
            cmd += ['-p', f'wait_for_readers:={readers}', '-p', 'wait_for_status_readers:=2']
            if lead_steps is not None:
                cmd += ['-p', f'lead_steps:={lead_steps}']
        if name == 'sensor_node':
            # its outputs' one reader, the recorder, before it reads anything
            cmd += ['-p', 'wait_for_readers:=1']
        if name == 'controller':
            # its commands to the plant and the recorder (volatile: from the first one)
            cmd += ['-p', 'wait_for_readers:=2']
        if name == 'inverse_kinematics':
            # the controller (or its replacement) and the recorder, so that a volatile
            # reader gets the first joint references too
            cmd += ['-p', 'wait_for_readers:=2']
        if name == 'plant_simulator':
            # controller, sensor_node and bag_recorder; the plant and the recorder
            cmd += ['-p', 'wait_for_subscribers:=3', '-p', 'wait_for_command_subscribers:=2',
                    '-p', 'wait_for_data_readers:=1',
                    '-p', 'wait_for_reference:=true', '-p', 'exit_when_finished:=false']
            if seed is not None:
                cmd += ['-p', f'scenario.disturbance.seed:={seed}']
        if name == 'bag_recorder':
            cmd += ['--params-file', str(run_file), '-p', 'use_sim_time:=true']
        cmd += list((extra or {}).get(name, []))
        commands[name] = cmd
    return commands


def bridge_command(host: str, port: int, python: str = sys.executable) -> list[str]:
    """The Foxglove bridge's command line (``--view``): no parameter file, it reads the
    graph as it runs."""
    return [python, '-m', f'engraver_ros.nodes.{BRIDGE}', '--ros-args',
            '-p', f'host:={host}', '-p', f'port:={port}']


def run_parameters(output_dir: Path, bag: str, storage: str, law: str, scenario: str,
                   seed: int, gains: Mapping[str, Any], replace: Sequence[str]) -> dict[str, Any]:
    """The recorder's parameters of a run (its bag, and what ran: the bag's custom_data):
    ``gains`` per law (kp, kd, gantry_kp, gantry_kd), not written with the controller
    replaced (the user's controller's gains are its own)."""
    return {'/**': {'ros__parameters': {
        'output_dir': str(output_dir), 'bag_name': bag, 'storage': storage,
        'run': {'law': law, 'scenario': scenario, 'seed': int(seed),
                'gains_json': '' if 'controller' in replace else json.dumps(gains),
                'replaced': ','.join(replace)}}}}


def law_gains(gains: Mapping[str, Any], gantry_gains: Mapping[str, Any]) -> dict[str, Any]:
    """Each law's gains as lists (a scalar is one value per joint): the recorder's
    ``run.gains_json``."""
    return {k: {'kp': list(map(float, _as_list(v[0]))), 'kd': list(map(float, _as_list(v[1]))),
                'gantry_kp': list(map(float, _as_list(gantry_gains[k][0], 2))),
                'gantry_kd': list(map(float, _as_list(gantry_gains[k][1], 2)))}
            for k, v in gains.items()}


def _as_list(value: Any, count: int = 3) -> list[Any]:
    """A gain as its list: a scalar is one value per joint (``count``)."""
    return list(value) if isinstance(value, (list, tuple)) else [value] * count


def composed_command(commands: Mapping[str, list[str]], log_dir: Path) -> list[str]:
    """The one process of a composed run: each node's arguments (after ``-m <module>``)
    written to ``<log_dir>/composed_nodes.json``, read by :mod:`engraver_ros.nodes.composed`."""
    node_args = log_dir / 'composed_nodes.json'
    node_args.write_text(json.dumps({name: cmd[3:] for name, cmd in commands.items()},
                                    indent=1), encoding='utf-8')
    return [sys.executable, '-m', 'engraver_ros.nodes.composed', str(node_args)]
