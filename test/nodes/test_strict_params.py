"""Strict parameter files, run-time parameters that apply or are read-only, and ranges.

Every bad file gives exit code 2 and one line naming the key or the file: by hand (a node
executable), through `engraver simulate` and through `engraver bringup`.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosutil import isolated_env, machine_overrides, ros_context, unique_domain

from engraver_ros.cli import main
from engraver_ros.core import ConfigError, MachineParams
from engraver_ros.core.parameter_files import (
    GRAPH_PARAMETERS,
    NODE_PARAMETERS,
    OWNED_NAMESPACES,
    read_parameter_file,
    resolve_run_files,
)
from engraver_ros.core.scenario import GAIN_MAX
from engraver_ros.nodes.bag_recorder import BagRecorder
from engraver_ros.nodes.controller import Controller
from engraver_ros.nodes.inverse_kinematics import InverseKinematics
from engraver_ros.nodes.parameters import check_overrides, check_params_files
from engraver_ros.nodes.plant_simulator import PlantSimulator
from engraver_ros.nodes.sensor_node import SensorNode
from engraver_ros.nodes.trajectory_generator import TrajectoryGenerator
from engraver_ros.paths import config_file

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config'
NODES = {'controller': Controller, 'plant_simulator': PlantSimulator,
         'trajectory_generator': TrajectoryGenerator, 'inverse_kinematics': InverseKinematics,
         'sensor_node': SensorNode, 'bag_recorder': BagRecorder}
NEEDS_MACHINE = ('controller', 'plant_simulator', 'trajectory_generator', 'inverse_kinematics',
                 'sensor_node')

#: Every parameter that may change at run time (all others are read-only), and a new value.
RUNTIME: dict[str, dict[str, Any]] = {
    'controller': {
        'controller.law': 'pd',
        **{f'controller.{law}.{k}': [11.0, 12.0, 13.0]
           for law in ('pd', 'pd_gravity', 'computed_torque') for k in ('kp', 'kd')},
        **{f'controller.{law}.{k}': [21.0, 22.0]
           for law in ('pd', 'pd_gravity', 'computed_torque') for k in ('gantry_kp', 'gantry_kd')},
        'controller.model.mass_scale': 1.2,
        'controller.model.payload_kg': 2.0,
        'controller.force_limit_n': 5000.0,
        'use_sim_time': True,
    },
    # a program's feed override and hold (the test's generator runs a program)
    'trajectory_generator': {'feed_override': 0.5, 'feed_hold': True, 'use_sim_time': True},
    # bringup's release of a plant it started held (set false: applies, held or not)
    'plant_simulator': {'hold_start': False, 'use_sim_time': True},
    **{name: {'use_sim_time': True} for name in NODES
       if name not in ('controller', 'trajectory_generator', 'plant_simulator')},
}


def params_file(tmp_path: Path, body: str, name: str = 'p.yaml') -> Path:
    """A parameter file: ``/**: ros__parameters:`` and ``body`` (indented 4)."""
    path = tmp_path / name
    path.write_text('/**:\n  ros__parameters:\n' + body)
    return path


def machine_text(drop: str | None = None, **changes: Any) -> str:
    """config/machine.yaml's text, without key ``drop`` and with some values changed."""
    text = (CONFIG / 'machine.yaml').read_text()
    if drop is not None:
        text = re.sub(rf'\n\s+{drop}:[^\n]*', '', text)
    for name, value in changes.items():
        text = re.sub(rf'(\n\s+{name}:)[^#\n]*', rf'\g<1> {value} ', text)
    return text


def make(name: str, ctx: Any, tmp_path: Path, extra: list[Parameter] | None = None) -> Node:
    overrides = [*(machine_overrides() if name in NEEDS_MACHINE else []), *(extra or [])]
    if name == 'bag_recorder':
        overrides.append(Parameter('output_dir', value=str(tmp_path)))
    if name == 'trajectory_generator':
        overrides += [Parameter('scenario.trajectory.type', value='program'),
                      Parameter('scenario.trajectory.file', value='paper_circle.ngc')]
    return NODES[name](context=ctx, parameter_overrides=overrides)


def close(node: Node) -> None:
    closer = getattr(node, 'close', None)
    if callable(closer):
        closer()
    node.destroy_node()


# -- the static table ---------------------------------------------------------------------

@pytest.mark.graph
def test_static_table_is_every_nodes_declared_parameters(tmp_path: Path) -> None:
    """core.parameter_files.NODE_PARAMETERS is what each node declares, exactly."""
    with ros_context() as (ctx, _):
        for name in NODES:
            node = make(name, ctx, tmp_path)
            try:
                declared = set(node._parameters)
                assert declared == set(NODE_PARAMETERS[name]), (
                    name, sorted(declared ^ set(NODE_PARAMETERS[name])))
                for key in declared:  # the node owns what it alone declares
                    others = [n for n in NODE_PARAMETERS if n != name
                              and key in NODE_PARAMETERS[n]]
                    if not others and key not in ('use_sim_time',
                                                   'start_type_description_service'):
                        assert any(key.startswith(p) if p.endswith('.') else key == p
                                   for p in OWNED_NAMESPACES[name]), (name, key)
            finally:
                close(node)


# -- parameter files, checked without a node ----------------------------------------------

@pytest.mark.parametrize(('body', 'match'), [
    ('    machine:\n      r1_mm: 0.4\n', r'p.yaml:4: unknown parameter machine.r1_mm'),
    ('    controller:\n      pd:\n        kpp: [1.0, 1.0, 1.0]\n',
     r'p.yaml:5: unknown parameter controller.pd.kpp'),
    ('    scenario:\n      trajectory:\n        radius: 0.1\n',
     r'p.yaml:5: unknown parameter scenario.trajectory.radius'),
    ('    sensors:\n      foo: 1\n', r'p.yaml:4: unknown parameter sensors.foo'),
    ('    rate_hzz: 500.0\n', r'p.yaml:3: unknown parameter rate_hzz \(no node of the graph'),
    ('    lead_steps:\n', r'p.yaml:3: parameter lead_steps has no value'),
    ('    initial_pose: [0, 0.1, 0.3]\n', r'initial_pose: an array must hold values of one'),
    ('    machine: [unclosed\n', r'p.yaml:4: not valid YAML'),
])
def test_bad_files_are_named_with_their_line(tmp_path: Path, body: str, match: str) -> None:
    path = params_file(tmp_path, body)
    with pytest.raises(ConfigError, match=match):
        read_parameter_file(path)
    with pytest.raises(ConfigError, match=match):
        check_params_files(['node', '--ros-args', '--params-file', str(path)])


def test_sections_and_files(tmp_path: Path) -> None:
    node_section = tmp_path / 'n.yaml'
    node_section.write_text('controller:\n  ros__parameters:\n    lead_steps: 3\n')
    with pytest.raises(ConfigError, match=r'n.yaml:3: unknown parameter lead_steps '
                       r'\(node controller has no such parameter\)'):
        read_parameter_file(node_section)
    other = tmp_path / 'o.yaml'
    other.write_text('/talker:\n  ros__parameters:\n    rate_hz: 3.0\n')
    with pytest.raises(ConfigError, match=r"o.yaml:1: section '/talker' names no node"):
        read_parameter_file(other)
    plain = tmp_path / 'plain.yaml'
    plain.write_text('machine:\n  r1_m: 0.4\n')
    with pytest.raises(ConfigError, match=r"plain.yaml:2: section 'machine': unexpected key"):
        read_parameter_file(plain)
    with pytest.raises(ConfigError, match=r'absent.yaml: cannot read parameter file'):
        check_params_files(['node', '--ros-args', '--params-file', str(tmp_path / 'absent.yaml')])
    good = read_parameter_file(CONFIG / 'machine.yaml')
    assert len(good.all_nodes()) == len(MachineParams.field_names())
    # numbers as rcl reads them: 1.0e12 is a double, not text
    big = read_parameter_file(params_file(tmp_path,
                                          '    controller:\n      force_limit_n: 1.0e12\n'))
    assert big.all_nodes() == {'controller.force_limit_n': 1.0e12}


def test_minus_p_names_are_checked() -> None:
    with pytest.raises(ConfigError, match=r'-p controller.pd.kpp:=\[1.0\]: unknown parameter'):
        check_params_files(['controller', '--ros-args', '-p', 'controller.pd.kpp:=[1.0]'])
    with pytest.raises(ConfigError, match=r'unknown parameter lead_steps \(node controller'):
        check_params_files(['controller', '--ros-args', '-p', 'controller:lead_steps:=3'])
    check_params_files(['x', '--ros-args', '-p', 'rate_hz:=500.0', '-p', 'plant_simulator:'
                        'substeps:=2', '--params-file', str(CONFIG / 'pd.yaml')])
    assert 'machine.r1_m' in GRAPH_PARAMETERS


# -- nodes ----------------------------------------------------------------------------------

@pytest.mark.graph
def test_a_node_refuses_an_undeclared_override_and_a_missing_machine_key(tmp_path: Path) -> None:
    with ros_context() as (ctx, _):
        node = make('controller', ctx, tmp_path, [Parameter('controller.pd.kpp', value=[1.0])])
        try:
            with pytest.raises(ConfigError, match=r'unknown parameter controller.pd.kpp '
                               r'\(controller declares no such parameter\)'):
                check_overrides(node)
        finally:
            close(node)
        node = make('controller', ctx, tmp_path, [Parameter('lead_steps', value=3)])
        check_overrides(node)  # the trajectory generator's: a /** section reaches all nodes
        close(node)
        lacking = [p for p in machine_overrides() if p.name != 'machine.home_zp_m']
        with pytest.raises(ConfigError, match=r'missing machine parameter machine.home_zp_m'):
            InverseKinematics(context=ctx, parameter_overrides=lacking)
        with pytest.raises(ConfigError, match=r'missing machine parameter machine.r1_m and '
                           r'\d+ more'):
            PlantSimulator(context=ctx)


# -- run-time parameters ------------------------------------------------------------------

@pytest.mark.graph
def test_every_runtime_parameter_applies_and_read_only_ones_are_refused(tmp_path: Path) -> None:
    with ros_context() as (ctx, _):
        for name in NODES:
            node = make(name, ctx, tmp_path)
            try:
                writable = {p for p in node._parameters
                            if not node.describe_parameter(p).read_only}
                assert writable == set(RUNTIME[name]), (name, sorted(writable))
                for key, value in RUNTIME[name].items():
                    result = node.set_parameters_atomically([Parameter(key, value=value)])
                    assert result.successful, (name, key, result.reason)
                    assert result.reason == ''
                    assert node.get_parameter(key).value == value
                read_only = sorted(set(node._parameters) - writable)[0]
                current = node.get_parameter(read_only).value
                refused = node.set_parameters_atomically([Parameter(read_only, value=current)])
                assert not refused.successful
                assert refused.reason == f'Trying to set a read-only parameter: {read_only}.'
                assert node._clock.ros_time_is_active  # use_sim_time applied (rclpy's)
            finally:
                close(node)


@pytest.mark.graph
def test_controller_changes_apply_to_its_laws(tmp_path: Path) -> None:
    with ros_context() as (ctx, _):
        node = make('controller', ctx, tmp_path)
        try:
            for key, value in RUNTIME['controller'].items():
                assert node.set_parameters_atomically([Parameter(key, value=value)]).successful
            ctrl: Any = node
            assert ctrl.law_name == 'pd'
            for law in ('pd', 'pd_gravity', 'computed_torque'):
                assert ctrl.gains[law] == ([11.0, 12.0, 13.0], [11.0, 12.0, 13.0])
                assert ctrl.gantry_gains[law] == ([21.0, 22.0], [21.0, 22.0])
                # the five joints' gains: the gantry's, then the rods'
                assert list(ctrl.laws[law].kp) == [21.0, 22.0, 11.0, 12.0, 13.0]
                assert list(ctrl.laws[law].kd) == [21.0, 22.0, 11.0, 12.0, 13.0]
            assert (ctrl.mass_scale, ctrl.payload_kg, ctrl.force_limit_n) == (1.2, 2.0, 5000.0)
            machine = MachineParams()
            assert list(ctrl.laws['pd'].force_limits_n) == [
                machine.gantry_x_force_max_n, machine.gantry_y_force_max_n, 5000.0, 5000.0,
                5000.0]
            for timeout in ('reference_timeout_s', 'state_timeout_s'):
                assert node.describe_parameter(timeout).read_only
        finally:
            close(node)


# -- ranges -------------------------------------------------------------------------------

@pytest.mark.graph
def test_gain_and_force_ranges_are_in_the_descriptors_and_enforced(tmp_path: Path) -> None:
    machine = MachineParams()
    with ros_context() as (ctx, _):
        node = make('controller', ctx, tmp_path)
        try:
            for law in ('pd', 'pd_gravity', 'computed_torque'):
                names = [f'controller.{law}.kp', f'controller.{law}.kd']
                kp, kd = node.describe_parameters(names)
                for desc, bound in ((kp, GAIN_MAX['kp']), (kd, GAIN_MAX['kd'])):
                    rng = desc.floating_point_range[0]
                    assert (rng.from_value, rng.to_value) == (0.0, bound)
                    assert f'each element in [0, {bound:g}]' in desc.additional_constraints
                assert ('1/s^2' if law == 'computed_torque' else 'N/m') in kp.description
            (limit,) = node.describe_parameters(['controller.force_limit_n'])
            assert limit.floating_point_range[0].to_value == machine.rod_force_max_n
            for key, value, reason in (
                    ('controller.pd.kp', [1e308, 1.0, 1.0], 'pd.kp must be <= 1000000000'),
                    ('controller.computed_torque.kd', [1.0, math.nan, 1.0], 'must be finite'),
                    ('controller.pd.kd', [-1.0, 1.0, 1.0], 'must be >= 0'),
                    ('controller.force_limit_n', 1e12, 'out of range'),
                    ('controller.force_limit_n', math.nan, 'out of range'),
                    ('controller.model.mass_scale', math.inf, 'out of range')):
                result = node.set_parameters_atomically([Parameter(key, value=value)])
                assert not result.successful, key
                assert key in result.reason and re.search(reason, result.reason), result.reason
        finally:
            close(node)
        with pytest.raises(ParameterException, match=r'must be <= 1000000000.*controller.pd.kp'):
            make('controller', ctx, tmp_path, [Parameter('controller.pd.kp',
                                                         value=[1e308, 1.0, 1.0])])


# -- simulate and bringup -----------------------------------------------------------------

BAD_FILES: dict[str, tuple[str, str]] = {
    # case: (file body under /**, what the one line must name)
    'machine_typo': ('    machine:\n      r1_mm: 0.4\n', 'machine.r1_mm'),
    'gain_typo': ('    controller:\n      pd:\n        kpp: [1.0, 1.0, 1.0]\n',
                  'controller.pd.kpp'),
    'trajectory_typo': ('    scenario:\n      trajectory:\n        radius: 0.1\n',
                        'scenario.trajectory.radius'),
    'sensor_typo': ('    sensors:\n      foo: 1\n', 'sensors.foo'),
    'top_level_typo': ('    rate_hzz: 500.0\n', 'rate_hzz'),
    'yaml_error': ('    controller: [unclosed\n', 'not valid YAML'),
    'huge_gain': ('    controller:\n      pd:\n        kp: [1.0e308, 1.0, 1.0]\n',
                  'controller.pd.kp'),
    'huge_force_limit': ('    controller:\n      force_limit_n: 1.0e12\n',
                         'controller.force_limit_n'),
}


def one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize('command', ['simulate', 'bringup'])
def test_bad_files_through_the_command_exit_2_with_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str) -> None:
    cases = {k: (params_file(tmp_path, body, f'{k}.yaml'), name)
             for k, (body, name) in BAD_FILES.items()}
    missing_key = tmp_path / 'lacking.yaml'
    missing_key.write_text(machine_text(drop='home_zp_m'))
    cases['missing_machine_key'] = (missing_key, 'machine.home_zp_m')
    cases['missing_file'] = (tmp_path / 'absent.yaml', 'absent.yaml')
    for case, (path, name) in cases.items():
        code = main([command, '--params-file', str(path), '--output-dir', str(tmp_path)]
                    if command == 'bringup' else [command, '--params-file', str(path)])
        line = one_error_line(capsys.readouterr().err)
        assert code == 2, (case, line)
        assert line.startswith('engraver: error: ') and name in line, (case, line)
    # a key the command sets itself is refused, naming the option
    rate = params_file(tmp_path, '    rate_hz: 500.0\n', 'rate.yaml')
    assert main([command, '--params-file', str(rate)]) == 2
    assert '--rate-hz' in one_error_line(capsys.readouterr().err)
    if command == 'simulate':  # a node's parameter simulate cannot honour
        sensors = params_file(tmp_path, '    sensors:\n      seed: 3\n', 'sensors.yaml')
        assert main([command, '--params-file', str(sensors)]) == 2
        assert 'sensors.seed is a node parameter' in one_error_line(capsys.readouterr().err)
    else:  # a sensor rate that does not divide the loop rate, both named
        sensors = params_file(tmp_path, '    sensors:\n      rate_hz: 300.0\n', 'sensors.yaml')
        assert main([command, '--params-file', str(sensors), '--rate-hz', '500']) == 2
        line = one_error_line(capsys.readouterr().err)
        assert 'sensors.rate_hz (300 Hz)' in line and 'rate_hz (500 Hz' in line


def test_simulate_and_bringup_classify_files_alike(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """A machine file among the params files is the machine (simulate honours it)."""
    mine = tmp_path / 'my_machine.yaml'
    mine.write_text(machine_text(r1_m=0.39))
    run = resolve_run_files([str(mine), 'pd.yaml'], find=config_file)
    assert run.machine.r1_m == 0.39
    assert run.machine_files == (mine,)
    assert run.controller.law == 'pd'
    assert run.scenario.name == 'paper_simulation'
    assert run.files[0] == config_file('paper_simulation.yaml') and run.files[1:] == (
        mine, config_file('pd.yaml'))
    # a partial machine file alone is not topped up from machine.yaml ...
    partial = params_file(tmp_path, '    machine:\n      payload_mass_kg: 2.0\n', 'payload.yaml')
    with pytest.raises(ConfigError, match=r'payload.yaml: missing machine parameter'):
        resolve_run_files([str(partial)], find=config_file)
    # ... but it overrides a machine file given explicitly
    both = resolve_run_files([str(partial)], find=config_file, machine='machine.yaml')
    assert both.machine.payload_mass_kg == 2.0 and both.machine.r1_m == MachineParams().r1_m
    short = params_file(tmp_path, '    scenario:\n      name: short\n      duration_s: 0.05\n'
                        '      trajectory:\n        type: hold\n'
                        '        point_m: [0.0, 0.0, -0.5]\n', 'short.yaml')
    assert main(['simulate', '--params-file', str(mine), '--params-file', str(short),
                 '--settle-s', '0.01', '--json']) == 0
    out = capsys.readouterr().out
    assert f'machine   {mine}' in out
    assert json.loads(out[out.index('{'):])['scenario'] == 'short'


@pytest.mark.graph
def test_by_hand_bad_files_exit_2_with_one_line(tmp_path: Path) -> None:
    """The node executables themselves (as in six terminals)."""
    typo = params_file(tmp_path, BAD_FILES['machine_typo'][0], 'typo.yaml')
    bad_yaml = params_file(tmp_path, BAD_FILES['yaml_error'][0], 'bad.yaml')
    sensor = params_file(tmp_path, BAD_FILES['sensor_typo'][0], 'sensor.yaml')
    lacking = tmp_path / 'lacking.yaml'
    lacking.write_text(machine_text(drop='r2_m'))
    machine = str(CONFIG / 'machine.yaml')
    cases = [
        ('controller', ['--params-file', machine, '--params-file', str(typo)], 'machine.r1_mm'),
        ('plant_simulator', ['--params-file', str(tmp_path / 'absent.yaml')], 'absent.yaml'),
        ('trajectory_generator', ['--params-file', str(bad_yaml)], 'bad.yaml:4: not valid'),
        ('sensor_node', ['--params-file', str(sensor)], 'sensors.foo'),
        ('inverse_kinematics', ['--params-file', str(lacking)], 'machine.r2_m'),
        ('controller', ['--params-file', machine, '-p', 'controller.pd.kpp:=[1.0]'],
         'controller.pd.kpp'),
    ]
    env = isolated_env(unique_domain())
    procs = [(name, expect, subprocess.Popen(
        [sys.executable, '-m', f'engraver_ros.nodes.{name}', '--ros-args', *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=env))
        for name, args, expect in cases]
    for name, expect, proc in procs:
        _, err = proc.communicate(timeout=60)
        line = one_error_line(err)
        assert proc.returncode == 2, (name, err)
        assert expect in line and ': error: ' in line, (name, line)


@pytest.mark.graph
def test_bringup_runs_at_500_hz_through_the_cli(tmp_path: Path) -> None:
    """--rate-hz reaches every node: the sensors follow the plant (sensors.rate_hz 0)."""
    short = params_file(tmp_path, '    scenario:\n      name: short\n      duration_s: 0.2\n'
                        '      trajectory:\n        type: hold\n'
                        '        point_m: [0.0, 0.0, -0.5]\n', 'short.yaml')
    out = subprocess.run(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(short),
         '--rate-hz', '500', '--output-dir', str(tmp_path), '--name', 'r500', '--quiet',
         '--json', '--timeout-s', '120', '--composed'],  # the nodes' own arguments, one process
        capture_output=True, text=True, timeout=180, env=isolated_env(unique_domain()),
        cwd=REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    from engraver_ros.bag import read_summary

    counts = read_summary(tmp_path / 'r500').counts
    assert counts['/joint_states'] == 100
    assert counts['/sensors/rod_1/wrench'] == 100  # every plant sample
