"""The real executables as separate processes, in lockstep, recorded to bags."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosutil import isolated_env, unique_domain

from engraver_ros.analysis import last_status
from engraver_ros.bagfile import read_messages, read_summary
from engraver_ros.nodes.common import TOPIC_TYPES

REPO = Path(__file__).resolve().parent.parent
DURATION_S = 1.5
STEPS = round(DURATION_S * 1000)

SCENARIO = f"""/**:
  ros__parameters:
    scenario:
      name: graph_test
      duration_s: {DURATION_S}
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
        seed: 4
"""


def bringup(tmp: Path, name: str, law_file: str, mode: str = 'lockstep') -> dict:
    scenario = tmp / 'graph_test.yaml'
    scenario.write_text(SCENARIO)
    out = subprocess.run(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(scenario),
         '--params-file', law_file, '--output-dir', str(tmp), '--name', name, '--quiet',
         '--json', '--timeout-s', '150', '--mode', mode],
        capture_output=True, text=True, timeout=200, env=isolated_env(unique_domain()),
        cwd=REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout[out.stdout.index('{'):])


@pytest.fixture(scope='module')
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    tmp = tmp_path_factory.mktemp('graph')
    return {'ct': bringup(tmp, 'ct', 'computed_torque.yaml'),
            'ct_again': bringup(tmp, 'ct_again', 'computed_torque.yaml'),
            'pd': bringup(tmp, 'pd', 'pd.yaml')}


def test_bag_holds_every_topic_with_its_type_and_count(runs: dict[str, dict]) -> None:
    bag = Path(runs['ct']['bag'])
    summary = read_summary(bag)
    expected = {n if n.startswith('/') else f'/{n}': t for n, t in TOPIC_TYPES.items()}
    # only when someone pushes, or changes a parameter after the start
    always = set(expected) - {'/disturbance/wrench', '/parameter_events'}
    assert always <= set(summary.types), sorted(always - set(summary.types))
    for topic in summary.types:
        assert summary.types[topic] == expected[topic], topic
    for topic in ('/joint_states', '/rod_forces/command', '/tip/state', '/disturbance/applied',
                  '/sensors/rod_1/wrench', '/sensors/tip_displacement'):
        assert summary.counts[topic] == STEPS, topic
    assert summary.custom_data['law'] == 'computed_torque'
    assert summary.custom_data['scenario'] == 'graph_test'
    assert summary.custom_data['mode'] == 'lockstep'
    for topic in summary.types:  # every message decodes
        assert len(read_messages(bag, topic)) == summary.counts[topic]


def test_one_state_and_one_command_per_step(runs: dict[str, dict]) -> None:
    bag = Path(runs['ct']['bag'])
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for _, m in read_messages(bag, 'joint_states')]
    assert stamps == [k * 1_000_000 for k in range(STEPS)]
    commands = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                for _, m in read_messages(bag, 'rod_forces/command')]
    assert commands == stamps


def test_computed_torque_converges_and_beats_pd(runs: dict[str, dict]) -> None:
    ct, pd = runs['ct'], runs['pd']
    assert ct['tip_error_max_m'] == pytest.approx(0.1, abs=1e-9)  # starts at home: 0.1 m off
    assert ct['settled_tip_error_max_m'] < 0.02
    assert pd['settled_tip_error_rms_m'] > 5 * ct['settled_tip_error_rms_m']
    assert read_summary(Path(pd['bag'])).custom_data['law'] == 'pd'


def test_two_lockstep_runs_are_identical(runs: dict[str, dict]) -> None:
    for topic, field in (('joint_states', 'position'), ('joint_states', 'velocity'),
                         ('rod_forces/command', 'effort')):
        a = np.array([getattr(m, field) for _, m in read_messages(Path(runs['ct']['bag']),
                                                                 topic)])
        b = np.array([getattr(m, field) for _, m in read_messages(Path(runs['ct_again']['bag']),
                                                                 topic)])
        assert a.shape == (STEPS, 3)
        np.testing.assert_array_equal(a, b)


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


def test_realtime_run_records_every_state_and_its_loop_figures(tmp_path: Path) -> None:
    """Realtime through the real executables: the plant's wall schedule and its figures."""
    run = bringup(tmp_path, 'rt', 'computed_torque.yaml', mode='realtime')
    bag = Path(run['bag'])
    summary = read_summary(bag)
    assert summary.custom_data['mode'] == 'realtime'
    assert summary.counts['/joint_states'] == STEPS
    assert 0 < summary.counts['/rod_forces/command'] <= STEPS
    plant = last_status(bag, 'plant_simulator')
    assert plant['message'].startswith('finished')
    assert 0.0 < float(plant['real_time_factor']) <= 1.0  # never ahead of the wall clock
    assert float(plant['achieved_rate_hz']) > 0.0
    assert float(plant['periods']) >= STEPS - 1
    assert 0.0 <= float(plant['missed_fraction']) <= 1.0
    assert 0.0 < float(plant['latency_p50_ms']) <= float(plant['latency_p99_ms']) \
        <= float(plant['latency_max_ms'])


def test_realtime_priority_is_checked_and_probed() -> None:
    from engraver_ros.bringup import bringup as run_bringup
    from engraver_ros.bringup import fifo_permitted
    assert fifo_permitted(0) is False
    assert isinstance(fifo_permitted(50), bool)  # root or CAP_SYS_NICE: True; else False
    with pytest.raises(ValueError, match='rt_priority must be 0..99, got 120'):
        run_bringup(mode='realtime', rt_priority=120, progress=None)
