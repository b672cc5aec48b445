"""The real executables as separate processes, in lockstep, recorded to bags."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosutil import circle_scenario, isolated_env, unique_domain

from engraver_ros.analysis import last_status
from engraver_ros.bag import read_messages, read_summary
from engraver_ros.nodes.topics import TOPIC_TYPES

REPO = Path(__file__).resolve().parents[2]
DURATION_S = 1.5
STEPS = round(DURATION_S * 1000)

SCENARIO = circle_scenario('graph_test', DURATION_S)


def start(tmp: Path, name: str, law_file: str, mode: str = 'lockstep', *extra: str,
          scenario_text: str = SCENARIO) -> subprocess.Popen[str]:
    scenario = tmp / 'graph_test.yaml'
    scenario.write_text(scenario_text)
    return subprocess.Popen(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(scenario),
         '--params-file', law_file, '--output-dir', str(tmp), '--name', name, '--quiet',
         '--json', '--timeout-s', '150', '--mode', mode, *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=isolated_env(unique_domain()), cwd=REPO)


def result(proc: subprocess.Popen[str]) -> dict:
    out, err = proc.communicate(timeout=200)
    assert proc.returncode == 0, out + err
    return json.loads(out[out.index('{'):])


@pytest.fixture(scope='module')
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """The two laws' runs, at once (lockstep: neither depends on the other's load): six
    processes, and pd's six nodes in one process (--composed, a third of the CPU)."""
    ct = start(tmp_path_factory.mktemp('ct'), 'ct', 'computed_torque.yaml')
    pd = start(tmp_path_factory.mktemp('pd'), 'pd', 'pd.yaml', 'lockstep', '--composed')
    return {'ct': result(ct), 'pd': result(pd)}


@pytest.mark.graph
def test_bag_holds_every_topic_with_its_type_and_count(runs: dict[str, dict]) -> None:
    bag = Path(runs['ct']['bag'])
    summary = read_summary(bag)
    expected = {n if n.startswith('/') else f'/{n}': t for n, t in TOPIC_TYPES.items()}
    # only when someone pushes, or changes a parameter after the start; only with a
    # program; only with a workpiece
    always = set(expected) - {'/disturbance/wrench', '/disturbance/received',
                              '/parameter_events', '/nc/status', '/cutting/force',
                              '/workpiece/markers'}
    assert always <= set(summary.types), sorted(always - set(summary.types))
    for topic in summary.types:
        assert summary.types[topic] == expected[topic], topic
    for topic in ('/joint_states', '/rod_forces/command', '/tip/state', '/disturbance/applied',
                  '/sensors/rod_1/wrench', '/sensors/tip_displacement',
                  '/sensors/gantry_encoders'):
        assert summary.counts[topic] == STEPS, topic
    assert summary.custom_data['law'] == 'computed_torque'
    assert summary.custom_data['scenario'] == 'graph_test'
    assert summary.custom_data['mode'] == 'lockstep'
    # bringup's run.* parameters and the nodes' reports agree; both nodes reported
    assert summary.custom_data['seed'] == '4' and 'machine' in summary.custom_data
    assert not {'run_parameters_disagree', 'missing_reports'} & set(summary.custom_data)
    decoded: Counter[str] = Counter()
    with AnyReader([bag]) as reader:  # every message decodes, in one pass over the bag
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            decoded[connection.topic] += 1
    assert decoded == summary.counts


@pytest.mark.graph
def test_one_state_and_one_command_per_step(runs: dict[str, dict]) -> None:
    bag = Path(runs['ct']['bag'])
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for _, m in read_messages(bag, 'joint_states')]
    assert stamps == [k * 1_000_000 for k in range(STEPS)]
    commands = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                for _, m in read_messages(bag, 'rod_forces/command')]
    assert commands == stamps


@pytest.mark.graph
def test_computed_torque_converges_and_beats_pd(runs: dict[str, dict]) -> None:
    ct, pd = runs['ct'], runs['pd']
    assert ct['tip_error_max_m'] == pytest.approx(0.1, abs=1e-9)  # starts at home: 0.1 m off
    assert ct['settled_tip_error_max_m'] < 0.02
    assert pd['settled_tip_error_rms_m'] > 5 * ct['settled_tip_error_rms_m']
    assert read_summary(Path(pd['bag'])).custom_data['law'] == 'pd'


@pytest.mark.graph
def test_a_lockstep_run_has_five_joints_and_the_gantry_clamped(runs: dict[str, dict]) -> None:
    """(Two runs equal bit for bit, and equal to the core loop: test_faults, whose clean
    run the concurrent and composed runs are compared with.)"""
    for topic, field in (('joint_states', 'position'), ('joint_states', 'velocity'),
                         ('rod_forces/command', 'effort')):
        a = np.array([getattr(m, field) for _, m in read_messages(Path(runs['ct']['bag']),
                                                                 topic)])
        assert a.shape == (STEPS, 5)  # gantry_x, gantry_y, rod_1..3
        np.testing.assert_array_equal(a[:, :2], 0.0)  # head_only: the gantry clamped


@pytest.mark.graph
def test_analyze_and_compare_the_graphs_bags(runs: dict[str, dict]) -> None:
    """End to end: the bags of the graph through `engraver analyze` and `engraver compare`."""
    from engraver_ros.cli import main

    ct, pd = Path(runs['ct']['bag']), Path(runs['pd']['bag'])
    assert main(['analyze', str(ct)]) == 0
    metrics = json.loads((ct.parent / f'{ct.name}.analysis' / 'metrics.json').read_text())
    assert metrics['law'] == 'computed_torque' and metrics['samples'] == STEPS
    # the analysis of the bag agrees with the summary bringup printed
    assert metrics['tip_error']['norm']['max_m'] == pytest.approx(runs['ct']['tip_error_max_m'])
    out = ct.parent / 'comparison'
    assert main(['compare', str(ct), str(pd), '--out', str(out)]) == 0
    table = [line for line in (out / 'compare.md').read_text().splitlines()
             if line.startswith('|')]
    assert len(table) == 2 + 2  # header, separator, one row per bag
    for name in ('compare_error_norm.png', 'compare_rod_forces.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.graph
@pytest.mark.realtime
def test_realtime_run_records_every_state_and_its_loop_figures(tmp_path: Path) -> None:
    """Realtime through the real executables: the plant's wall schedule and its figures
    (0.5 s: a realtime run's CPU goes with its length)."""
    steps = 500
    run = result(start(tmp_path, 'rt', 'computed_torque.yaml', 'realtime',
                       scenario_text=circle_scenario('graph_test', steps / 1000)))
    bag = Path(run['bag'])
    summary = read_summary(bag)
    assert summary.custom_data['mode'] == 'realtime'
    assert summary.counts['/joint_states'] == steps
    assert 0 < summary.counts['/rod_forces/command'] <= steps
    plant = last_status(bag, 'plant_simulator')
    assert plant['message'].startswith('finished')
    assert 0.0 < float(plant['real_time_factor']) <= 1.0  # never ahead of the wall clock
    assert float(plant['achieved_rate_hz']) > 0.0
    assert float(plant['periods']) >= steps - 1
    assert 0.0 <= float(plant['missed_fraction']) <= 1.0
    assert 0.0 < float(plant['latency_p50_ms']) <= float(plant['latency_p99_ms']) \
        <= float(plant['latency_max_ms'])


def test_realtime_priority_is_checked_and_probed() -> None:
    from engraver_ros.launcher import BringupOptions, fifo_permitted
    assert fifo_permitted(0) is False
    assert isinstance(fifo_permitted(50), bool)  # root or CAP_SYS_NICE: True; else False
    with pytest.raises(ValueError, match='rt_priority must be 0..99, got 120'):
        BringupOptions(mode='realtime', rt_priority=120, progress=None)


@pytest.mark.graph
def test_graph_by_hand_records_what_the_nodes_ran(tmp_path: Path) -> None:
    """The README's six commands (the recorder without bringup's run.* parameters but
    run.law and a stale run.scenario): the bag's custom_data holds the machine, the
    disturbance and its seed, the law and gains the nodes reported; the stale scenario
    is named in run_parameters_disagree."""
    import time

    from rclpy.node import Node
    from rosutil import ros_context, spin_until, stop_in_order
    from ruamel.yaml import YAML

    from engraver_ros.core import load_controller_config
    from engraver_ros.paths import config_file

    scenario = tmp_path / 'by_hand.yaml'
    scenario.write_text(SCENARIO.replace('graph_test', 'by_hand')
                        .replace(f'duration_s: {DURATION_S}', 'duration_s: 0.3'))
    machine, law_file = str(config_file('machine.yaml')), str(config_file('computed_torque.yaml'))
    args = {
        'bag_recorder': ['--params-file', machine, '-p', 'use_sim_time:=true',
                         '-p', 'run.law:=computed_torque', '-p', 'run.scenario:=paper_simulation',
                         '-p', f'output_dir:={tmp_path}', '-p', 'bag_name:=by_hand'],
        'sensor_node': ['--params-file', machine],
        'controller': ['--params-file', machine, '--params-file', law_file],
        'inverse_kinematics': ['--params-file', machine],
        'trajectory_generator': ['--params-file', machine, '--params-file', str(scenario)],
        'plant_simulator': ['--params-file', machine, '--params-file', str(scenario),
                            '-p', 'wait_for_subscribers:=3'],
    }
    domain = unique_domain()
    env = isolated_env(domain)
    logs = {name: open(tmp_path / f'{name}.log', 'wb') for name in args}
    procs = {name: subprocess.Popen(
        [sys.executable, '-m', f'engraver_ros.nodes.{name}', '--ros-args', *a],
        stdout=logs[name], stderr=subprocess.STDOUT, env=env, cwd=REPO)
        for name, a in args.items()}
    try:
        with ros_context(domain) as (context, executor):
            node = Node('watch', context=context)
            executor.add_node(node)
            # by hand the plant's process ends with its run (exit_when_finished); its last
            # status may come before a reader of this process matched, its log stays
            assert spin_until(executor, lambda: procs['plant_simulator'].poll() is not None,
                              timeout_s=90.0)
            assert procs['plant_simulator'].returncode == 0
            assert 'finished: 300 steps' in (tmp_path / 'plant_simulator.log').read_text()
            end = time.monotonic() + 1.0  # the recorder catches up
            spin_until(executor, lambda: time.monotonic() > end, timeout_s=2.0)
            node.destroy_node()
        assert stop_in_order(procs) == dict.fromkeys(procs, 0)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for f in logs.values():
            f.close()
    custom = read_summary(tmp_path / 'by_hand').custom_data
    yaml_machine = YAML(typ='safe').load(Path(machine).read_text())['/**'][
        'ros__parameters']['machine']
    assert json.loads(custom['machine']) == yaml_machine
    config = load_controller_config(law_file)
    assert custom['law'] == config.law == 'computed_torque'
    def per_joint(v: Any, n: int = 3) -> list[float]:
        return [float(x) for x in v] if isinstance(v, list | tuple) else [float(v)] * n

    assert json.loads(custom['gains']) == {
        law: {'kp': per_joint(kp), 'kd': per_joint(kd),
              'gantry_kp': per_joint(config.gantry_gains[law][0], 2),
              'gantry_kd': per_joint(config.gantry_gains[law][1], 2)}
        for law, (kp, kd) in config.gains.items()}
    assert json.loads(custom['controller_model'])['mass_scale'] == 1.0
    assert json.loads(custom['disturbance'])['type'] == 'uniform_random'
    assert custom['seed'] == '4'
    assert (custom['scenario'], custom['duration_s']) == ('by_hand', '0.3')
    assert (custom['rate_hz'], custom['mode']) == ('1000.0', 'lockstep')
    assert custom['run_parameters_disagree'] == 'scenario'
    assert 'missing_reports' not in custom
