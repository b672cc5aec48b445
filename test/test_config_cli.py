"""Shipped configuration files, the `engraver` command, and the installed layout."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from engraver_ros import __version__
from engraver_ros.cli import main
from engraver_ros.core import (
    ConfigError,
    ControllerConfig,
    MachineParams,
    load_controller_config,
    load_scenario,
)
from engraver_ros.paths import config_dir

REPO_CONFIG = Path(__file__).resolve().parent.parent / 'config'


def test_law_files_select_their_law() -> None:
    for name in ('pd', 'pd_gravity', 'computed_torque'):
        config = load_controller_config(REPO_CONFIG / f'{name}.yaml')
        assert config.law == name
        assert config.make_law(MachineParams()).name == name
    ct = load_controller_config(REPO_CONFIG / 'computed_torque.yaml')
    assert ct.gains['computed_torque'] == ([8000.0] * 3, [89.4] * 3)  # the gain sweep's choice


def test_later_files_win() -> None:
    config = load_controller_config(REPO_CONFIG / 'pd.yaml', REPO_CONFIG / 'computed_torque.yaml')
    assert config.law == 'computed_torque'
    assert config.gains['pd'][0] == [2000.0] * 3


def test_scenarios_load() -> None:
    paper = load_scenario(REPO_CONFIG / 'paper_simulation.yaml')
    assert (paper.name, paper.duration_s) == ('paper_simulation', 7.0)
    assert paper.make_disturbance().kind == 'uniform_random'
    assert paper.make_disturbance(seed=5).seed == 5  # type: ignore[attr-defined]
    exp = load_scenario(REPO_CONFIG / 'experiment_1kN.yaml')
    assert exp.make_trajectory().kind == 'line'
    assert exp.make_disturbance().kind == 'pulse'


def write(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / name
    path.write_text('/**:\n  ros__parameters:\n' + body)
    return path


def test_bad_controller_files(tmp_path: Path) -> None:
    bad_law = write(tmp_path, 'l.yaml', '    controller:\n      law: lqr\n')
    with pytest.raises(ConfigError, match=r'l.yaml: controller.law must be one of'):
        load_controller_config(bad_law)
    bad_gain = write(tmp_path, 'g.yaml', '    controller:\n      pd:\n        kp: -5.0\n')
    with pytest.raises(ConfigError, match=r'g.yaml: controller.pd.kp must be in \[0, 1e\+09\]'):
        load_controller_config(bad_gain)
    typo = write(tmp_path, 't.yaml', '    controller:\n      pd:\n        kpp: 5.0\n')
    with pytest.raises(ConfigError, match=r'unknown parameter controller.pd.kpp'):
        load_controller_config(typo)
    scale = write(tmp_path, 's.yaml', '    controller:\n      model:\n        mass_scale: 0\n')
    with pytest.raises(ConfigError, match='mass_scale'):
        load_controller_config(scale)


def test_bad_scenario_files(tmp_path: Path) -> None:
    none = write(tmp_path, 'n.yaml', '    other: 1\n')
    with pytest.raises(ConfigError, match=r'n.yaml: no scenario'):
        load_scenario(none)
    dur = write(tmp_path, 'd.yaml', '    scenario:\n      duration_s: -1.0\n')
    with pytest.raises(ConfigError, match=r'scenario.duration_s must be a positive'):
        load_scenario(dur)
    traj = write(tmp_path, 'tr.yaml', '    scenario:\n      duration_s: 1.0\n      trajectory:\n'
                 '        type: circle\n        radius_m: -0.1\n')
    with pytest.raises(ConfigError, match=r'tr.yaml: scenario.radius_m must be finite and > 0'):
        load_scenario(traj)


def short_scenario(tmp_path: Path) -> Path:
    return write(tmp_path, 'short.yaml', '    scenario:\n      name: short\n      duration_s: 0.3\n'
                 '      trajectory:\n        type: circle\n        radius_m: 0.02\n'
                 '        ramp_s: 0.2\n      disturbance:\n        type: step\n'
                 '        magnitude_n: 100.0\n        start_s: 0.1\n')


def test_cli_simulate_prints_a_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['simulate', '--scenario', str(short_scenario(tmp_path)), '--law', 'pd_gravity',
                 '--settle-s', '0.1', '--json'])
    out = capsys.readouterr().out
    assert code == 0
    assert 'ran 300 steps' in out
    summary = json.loads(out[out.index('{'):])
    assert summary['law'] == 'pd_gravity' and summary['scenario'] == 'short'
    assert summary['whole_run']['tip_error_max_m'] > 0.0


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['simulate', '--scenario', str(tmp_path / 'missing.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('engraver: error: ') and 'missing.yaml' in err
    assert err.count('\n') == 1
    bad = write(tmp_path, 'bad.yaml', '    controller:\n      law: lqr\n')
    assert main(['simulate', '--params-file', str(bad)]) == 2
    assert 'controller.law must be one of' in capsys.readouterr().err


def test_a_partial_machine_file_is_refused_with_how_to_layer_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--machine names the whole machine: a file of a few changed keys is refused (exit 2),
    and the error says how to layer it after the whole machine, which then works."""
    mine = write(tmp_path, 'mine.yaml', '    machine:\n      r1_m: 0.31\n      r2_m: 0.16\n')
    for command in (['simulate'], ['bringup', '--quiet']):
        assert main([*command, '--machine', str(mine)]) == 2, command
        err = capsys.readouterr().err
        assert 'missing machine parameter machine.' in err and 'more' in err
        assert ('--params-file config/machine.yaml --params-file yours.yaml' in err), err
    # the layering the error names: the whole machine, then the changes
    from engraver_ros.core.parameter_files import resolve_run_files
    from engraver_ros.paths import config_file

    run = resolve_run_files([str(REPO_CONFIG / 'machine.yaml'), str(mine)], find=config_file)
    assert (run.machine.r1_m, run.machine.r2_m) == (0.31, 0.16)


@pytest.mark.parametrize('node', ['trajectory_generator', 'inverse_kinematics', 'controller',
                                  'plant_simulator', 'sensor_node', 'bag_recorder'])
def test_every_node_answers_help_with_what_it_takes(node: str, tmp_path: Path) -> None:
    """``<node> --help`` exits 0 at once (no node starts, no bag is written) and says what
    the node does, its files and its parameters."""
    out = subprocess.run([sys.executable, '-m', f'engraver_ros.nodes.{node}', '--help'],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f'usage: {node} ')
    assert f'{node}:' in out.stdout  # the module's description
    assert 'parameters (docs/graph.md' in out.stdout
    if node != 'bag_recorder':
        assert 'machine.yaml' in out.stdout
    assert not any(tmp_path.iterdir())  # the recorder wrote no bag


def test_config_dir_is_found() -> None:
    assert (config_dir() / 'machine.yaml').is_file()


def installed_prefix() -> Path:
    prefix = Path(sys.prefix)
    if not (prefix / 'lib' / 'engraver_ros').is_dir():
        pytest.skip('engraver_ros is not installed into this interpreter (make install)')
    return prefix


def test_installed_layout_for_ros2_run() -> None:
    """ros2 run looks for <prefix>/lib/PKG/EXE and the ament index marker."""
    prefix = installed_prefix()
    assert (prefix / 'share/ament_index/resource_index/packages/engraver_ros').is_file()
    assert (prefix / 'share/engraver_ros/package.xml').is_file()
    shipped = sorted(p.name for p in REPO_CONFIG.glob('*.yaml'))
    assert sorted(p.name for p in (prefix / 'share/engraver_ros/config').glob('*.yaml')) == shipped
    for name in ('trajectory_generator', 'inverse_kinematics', 'controller', 'plant_simulator',
                 'sensor_node', 'bag_recorder', 'engraver'):
        assert (prefix / 'lib/engraver_ros' / name).stat().st_mode & 0o111, name
        assert (prefix / 'bin' / name).is_file(), name
    launcher = prefix / 'lib/engraver_ros/engraver'
    out = subprocess.run([str(launcher), '--version'], capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.strip() == f'engraver {__version__}'


def test_module_entry_point() -> None:
    out = subprocess.run([sys.executable, '-m', 'engraver_ros.cli', '--version'],
                         capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == f'engraver {__version__}'


def test_default_controller_config() -> None:
    assert ControllerConfig().law == 'computed_torque'


def test_core_is_free_of_rclpy() -> None:
    code = ('import sys, engraver_ros.core, engraver_ros.cli; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    subprocess.run([sys.executable, '-c', code], timeout=60, check=True)


def test_graph_benchmark_verdicts_name_each_target_per_mode() -> None:
    from engraver_ros.bench import GRAPH_TARGETS, graph_verdicts

    figures = {'echo_paced_1khz_rtt_p99_ms': 1.0,
               'lockstep_cpu_us_per_step_total': 800.0, 'lockstep_real_time_factor_median': 2.4,
               'realtime_1000hz_missed_fraction': 0.009, 'realtime_1000hz_latency_p99_ms': 1.6,
               'tcp_lockstep_cpu_us_per_step_total': 801.0,
               'tcp_lockstep_real_time_factor_median': 2.5}
    assert GRAPH_TARGETS['cpu_us_per_step'] == 800.0
    assert graph_verdicts(figures) == {
        'cpu_us_per_step': True, 'lockstep_real_time_factor': False,
        'realtime_1000hz_missed': True, 'realtime_1000hz_p99': False,
        'tcp_cpu_us_per_step': False, 'tcp_lockstep_real_time_factor': True}


@pytest.mark.graph
def test_echo_reports_round_trips_and_the_cpu_of_both_ends() -> None:
    """The benchmark's platform floor: every ping comes back, and both processes' CPU is
    counted (the pong's from its first ping to its last, then it exits by itself)."""
    from rosutil import isolated_env, unique_domain

    env = isolated_env(unique_domain())
    code = ('import json, engraver_ros.bench.echo as e; '
            'print(json.dumps(e.measure_echo(200, None)))')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=90, check=True)
    echo = json.loads(out.stdout.strip().splitlines()[-1])
    assert echo['round_trips'] == 200.0
    assert 0.0 < echo['rtt_p50_ms'] <= echo['rtt_p99_ms'] <= echo['rtt_max_ms']
    # a round trip is two deliveries and two publications: never free, the pong's share of
    # it less than the whole
    assert 0.0 < echo['pong_cpu_us_per_round_trip'] < echo['cpu_us_per_round_trip']
