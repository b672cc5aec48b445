"""Part programs through the node graph: bit for bit the core loop, nc/status, feed override."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from rosutil import (
    bag_messages,
    isolated_env,
    machine_overrides,
    ros_context,
    spin_until,
    unique_domain,
)
from trajectory_msgs.msg import MultiDOFJointTrajectory

from engraver_ros.contract import stamp_ns
from engraver_ros.core import load_controller_config, load_machine_params, simulate
from engraver_ros.nc.run import load_program_run
from engraver_ros.nodes.qos import LIVE_QOS, LOCKSTEP_QOS, READER_QOS
from engraver_ros.nodes.trajectory_generator import TrajectoryGenerator
from engraver_ros.paths import config_file

#: Every test here runs ROS 2 nodes (``-m "not graph"`` leaves them out).
pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]
RATE_HZ = 1000.0

#: A short program: a rapid, a line, a dwell, a quarter arc and a line back (about 2 s).
PROGRAM = """%
(test program: mm, work origin on the head axis at the paper's depth)
G17 G21 G90 G94 G64 P0.01
G0 X10 Y0
G1 X30 Y0 F3000
G4 P0.2
G3 X30 Y20 I0 J10
G1 X10 Y20
M2
%
"""


def bringup_command(folder: Path, program: Path, name: str, *extra: str) -> list[str]:
    """The program's run without a workpiece: it moves the tip in the stock's top plane."""
    return [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--program', str(program),
            '--params-file', 'computed_torque.yaml', '--params-file', 'no_workpiece.yaml',
            '--output-dir', str(folder), '--name',
            name, '--quiet', '--json', '--timeout-s', '240', *extra]


def start_bringup(folder: Path, program: Path, name: str, domain: int,
                  *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(bringup_command(folder, program, name, *extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=isolated_env(domain), cwd=REPO)


def clock_watch(ctx: Any, ex: Any) -> tuple[Any, list[float]]:
    """A node on ``ctx`` whose list's item 0 follows /clock [s]."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    node = Node('test_watch', context=ctx)
    ex.add_node(node)
    now = [0.0]
    # the newest only: a loaded test process that took every tick fell seconds behind
    node.create_subscription(Clock, '/clock', lambda m: now.__setitem__(
        0, m.clock.sec + m.clock.nanosec * 1e-9), 1)
    return node, now


def run_bringup(folder: Path, program: Path, name: str,
                *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(bringup_command(folder, program, name, *extra), capture_output=True,
                          text=True, env=isolated_env(unique_domain()), cwd=REPO, timeout=300)


messages = bag_messages


@pytest.fixture(scope='module')
def program_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp('nc_graph')
    program = folder / 'square_arc.ngc'
    program.write_text(PROGRAM)
    # six processes: the stopped-generator run's bytes are compared with these (a run of
    # the six nodes in one process, --composed, records strings without DDS's trailing
    # padding)
    done = run_bringup(folder, program, 'program')
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout[done.stdout.index('{'):])
    return {'bag': folder / 'program', 'program': program, 'result': result}


def test_a_program_through_the_graph_equals_the_core_loop_bit_for_bit(
        program_run: dict[str, Any]) -> None:
    machine = load_machine_params(config_file('machine.yaml'))
    law = load_controller_config(config_file('computed_torque.yaml')).make_law(machine)
    planned = load_program_run({'type': 'program', 'file': str(program_run['program'])},
                               machine, RATE_HZ)
    steps = round(planned.end_s * RATE_HZ)
    core = simulate(machine, law, planned.path, steps / RATE_HZ, rate_hz=RATE_HZ)
    states = messages(program_run['bag'], '/joint_states')
    commands = messages(program_run['bag'], '/rod_forces/command')
    # the run ends with the program: its planned motion plus the settling time
    assert len(states) == len(commands) == steps
    positions = np.array([m.position for m in states])
    np.testing.assert_array_equal(positions[:, :2], 0.0)  # head_only: the gantry clamped
    np.testing.assert_array_equal(positions[:, 2:], core.rod_lengths)
    np.testing.assert_array_equal(np.array([m.velocity for m in states])[:, 2:], core.rod_rates)
    efforts = np.array([m.effort for m in commands])
    np.testing.assert_array_equal(efforts[:, :2], 0.0)
    np.testing.assert_array_equal(efforts[:, 2:], core.rod_forces)
    refs = messages(program_run['bag'], '/tip/reference')
    tips = np.array([[p.transforms[0].translation.x, p.transforms[0].translation.y,
                      p.transforms[0].translation.z] for m in refs for p in m.points])
    np.testing.assert_array_equal(tips[:steps], core.tip_reference)
    assert program_run['result']['warnings'] == []


def test_nc_status_ties_the_samples_to_the_program_lines(program_run: dict[str, Any]) -> None:
    text = program_run['program'].read_text()
    statuses = messages(program_run['bag'], '/nc/status')
    values = [{kv.key: kv.value for kv in m.status[0].values} for m in statuses]
    stamps = [stamp_ns(m.header.stamp) for m in statuses]
    assert stamps == sorted(set(stamps))  # one status a step at most, in order
    # the changes (a status repeats the last one at the end of each batch of references)
    changes = [(int(v['line']), v['state'], m.status[0].message)
               for i, (m, v) in enumerate(zip(statuses, values, strict=True))
               if i == 0 or (v['line'], v['state']) != (values[i - 1]['line'],
                                                        values[i - 1]['state'])]
    # every line in order: G0 on line 4, G1 5, the dwell 6, G3 7, G1 8, then the end
    assert changes == [(4, 'running', 'G0 X10 Y0'), (5, 'running', 'G1 X30 Y0 F3000'),
                       (6, 'dwell', 'G4 P0.2'), (7, 'running', 'G3 X30 Y20 I0 J10'),
                       (8, 'running', 'G1 X10 Y20'), (9, 'done', ''), (9, 'finished', '')]
    steps = len(messages(program_run['bag'], '/joint_states'))
    assert stamps[-1] == round(steps * 1e9 / RATE_HZ)
    assert {v['end_step'] for v in values} == {str(steps)}
    import hashlib
    digest = hashlib.sha256(text.encode()).hexdigest()
    assert {v['sha256'] for v in values} == {digest}
    meta = yaml.safe_load((program_run['bag'] / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information']['custom_data']
    assert custom['program_sha256'] == digest
    assert custom['program_text'] == text
    assert custom['program'] == str(program_run['program'].resolve())


@pytest.mark.parametrize('body, where', [
    ('G17 G21\nG1 X10 F100\nG5 X1\nM2\n', 'bad.ngc:3:1: G5'),
    ('G17 G21\nG1 X10 F100\nG1 X400 F100\nM2\n', 'bad.ngc:3'),
])
def test_a_bad_program_exits_2_before_any_node_starts(tmp_path: Path, body: str,
                                                      where: str) -> None:
    program = tmp_path / 'bad.ngc'
    program.write_text(body)
    done = run_bringup(tmp_path, program, 'bad')
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('engraver: error: '), done.stderr
    assert where in lines[0]
    assert not (tmp_path / 'bad').exists()  # nothing ran


def generator(ctx: Any, program: Path, **extra: Any) -> TrajectoryGenerator:
    overrides = [*machine_overrides(), Parameter('scenario.trajectory.type', value='program'),
                 Parameter('scenario.trajectory.file', value=str(program)),
                 Parameter('lead_steps', value=100)]
    overrides += [Parameter(k, value=v) for k, v in extra.items()]
    return TrajectoryGenerator(context=ctx, parameter_overrides=overrides)


def test_feed_override_and_hold_apply_from_the_next_reference(tmp_path: Path) -> None:
    program = tmp_path / 'p.ngc'
    program.write_text(PROGRAM)
    with ros_context() as (ctx, ex):
        node = generator(ctx, program)
        ex.add_node(node)
        refs: dict[int, Any] = {}
        statuses: list[Any] = []
        reader = node.create_subscription(
            MultiDOFJointTrajectory, 'tip/reference',
            lambda m: refs.__setitem__(stamp_ns(m.header.stamp), m.points[0]), READER_QOS)
        node.create_subscription(DiagnosticArray, 'nc/status', statuses.append, LOCKSTEP_QOS)
        assert spin_until(ex, lambda: len(refs) == 101, timeout_s=20.0)
        # out of range, and not a number of the range: refused with the reason
        for bad in (0.05, 2.5):
            result = node.set_parameters_atomically([Parameter('feed_override', value=bad)])
            assert not result.successful and 'feed_override' in result.reason
        planned = load_program_run({'type': 'program', 'file': str(program)},
                                   node_machine(), RATE_HZ).path
        result = node.set_parameters_atomically([Parameter('feed_override', value=0.5)])
        assert result.successful, result.reason
        planned.set_feed_scale(0.101, 0.5)
        node.publish_until(1500)
        assert spin_until(ex, lambda: len(refs) == 1501, timeout_s=20.0)
        for k in (100, 101, 700, 1500):
            expected = planned.sample(k / RATE_HZ).position
            got = refs[round(k * 1e9 / RATE_HZ)].transforms[0].translation
            assert [got.x, got.y, got.z] == list(expected), k
        # the end moved with the override: the planned end at 50 % from t = 0.101 s
        ends = {kv.value for m in statuses for kv in m.status[0].values
                if kv.key == 'end_step'}
        assert str(round((planned.duration_s + 0.5) * RATE_HZ)) in ends
        # a reader that comes now (as `ros2 topic echo --once nc/status`: rclpy's default
        # QoS) gets the current status, with the new feed scale, not the first one
        echoed: list[Any] = []
        echo = node.create_subscription(DiagnosticArray, 'nc/status', echoed.append, 10)
        assert spin_until(ex, lambda: echo.get_publisher_count() >= 1)
        node.publish_until(1600)
        assert spin_until(ex, lambda: bool(echoed))
        first = {kv.key: kv.value for kv in echoed[0].status[0].values}
        assert float(first['feed_scale']) == 0.5
        assert stamp_ns(echoed[0].header.stamp) > round(1500 * 1e9 / RATE_HZ)
        node.destroy_subscription(echo)
        result = node.set_parameters_atomically([Parameter('feed_hold', value=True)])
        assert result.successful, result.reason
        node.publish_until(2500)
        assert spin_until(ex, lambda: len(refs) == 2501, timeout_s=20.0)
        last = [refs[round(k * 1e9 / RATE_HZ)] for k in (2400, 2500)]
        assert last[0].transforms[0].translation == last[1].transforms[0].translation
        assert last[1].velocities[0].linear.x == last[1].velocities[0].linear.y == 0.0
        assert spin_until(ex, lambda: any(
            kv.value == 'held' for m in statuses for kv in m.status[0].values), timeout_s=20.0)
        # held: no end until it resumes
        assert {kv.key: kv.value for kv in statuses[-1].status[0].values}['end_step'] == 'none'
        result = node.set_parameters_atomically([Parameter('feed_hold', value=False)])
        assert result.successful, result.reason
        node.publish_until(100000)
        assert spin_until(ex, lambda: any(
            kv.value == 'finished' for m in statuses for kv in m.status[0].values),
            timeout_s=30.0)
        node.destroy_subscription(reader)
        node.destroy_node()


def node_machine() -> Any:
    return load_machine_params(config_file('machine.yaml'))


def test_feed_override_needs_a_program() -> None:
    with ros_context() as (ctx, _):
        node = TrajectoryGenerator(context=ctx, parameter_overrides=machine_overrides())
        result = node.set_parameters_atomically([Parameter('feed_override', value=0.5)])
        assert not result.successful
        assert 'needs a program trajectory' in result.reason
        node.destroy_node()


def test_analyze_reports_the_contour_error_of_a_program_run(program_run: dict[str, Any],
                                                            tmp_path: Path) -> None:
    from engraver_ros.analysis import analyze_bag

    result = analyze_bag(program_run['bag'], out_dir=tmp_path)
    contour = result.metrics['contour']
    assert contour is not None and (tmp_path / 'contour_error.png').is_file()
    # closed forms: the true tips against the programmed segments and the half circle
    tips = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                     for m in messages(program_run['bag'], '/tip/state')])
    xy, dz = tips[:, :2], tips[:, 2] + 0.5

    def to_segment(a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
        a_, d = np.array(a), np.array(b) - np.array(a)
        u = np.clip((xy - a_) @ d / (d @ d), 0.0, 1.0)
        return np.hypot(np.linalg.norm(xy - (a_ + u[:, None] * d), axis=1), dz)

    rel = xy - [0.03, 0.01]
    on_arc = rel[:, 0] >= 0.0  # the half circle x >= 30 mm about (30, 10) mm, r = 10 mm
    arc = np.where(on_arc, np.hypot(np.hypot(rel[:, 0], rel[:, 1]) - 0.01, dz), np.inf)
    ends = np.minimum(np.hypot(np.linalg.norm(xy - [0.03, 0.0], axis=1), dz),
                      np.hypot(np.linalg.norm(xy - [0.03, 0.02], axis=1), dz))
    brute = np.min([to_segment((0.0, 0.0), (0.01, 0.0)), to_segment((0.01, 0.0), (0.03, 0.0)),
                    arc, ends, to_segment((0.03, 0.02), (0.01, 0.02))], axis=0)
    assert contour['max_m'] == pytest.approx(float(np.max(brute)), abs=1e-12)
    assert contour['rms_m'] == pytest.approx(float(np.sqrt(np.mean(brute ** 2))), abs=1e-12)
    assert set(contour['per_line']) == {'4', '5', '6', '7', '8', '9'}
    assert sum(v['samples'] for v in contour['per_line'].values()) == len(tips)


def test_the_paper_circle_program_runs_the_built_in_circle(tmp_path: Path) -> None:
    """config/programs/paper_circle.ngc through the graph: its G2 block's references lie on
    the built-in circle (r = 0.1 m about (0, 0, -0.5) m) and cruise at its speed. At
    250 Hz: the program's 7.2 s in 1,800 steps, not 7,200 (the references are the
    planner's samples at the plant's steps, whatever the rate)."""
    rate_hz = 250.0
    done = run_bringup(tmp_path, REPO / 'config' / 'programs' / 'paper_circle.ngc', 'circle',
                       '--rate-hz', f'{rate_hz:g}', '--composed')
    assert done.returncode == 0, done.stderr
    bag = tmp_path / 'circle'
    statuses = messages(bag, '/nc/status')
    start = next(stamp_ns(m.header.stamp) for m in statuses
                 if m.status[0].message.startswith('G2'))
    end = next(stamp_ns(m.header.stamp) for m in statuses
               if any(kv.value == 'done' for kv in m.status[0].values))
    refs = [m for m in messages(bag, '/tip/reference')
            if start <= stamp_ns(m.header.stamp) < end]
    p = np.array([[m.points[0].transforms[0].translation.x,
                   m.points[0].transforms[0].translation.y,
                   m.points[0].transforms[0].translation.z] for m in refs])
    v = np.array([[m.points[0].velocities[0].linear.x, m.points[0].velocities[0].linear.y]
                  for m in refs])
    radius = np.hypot(p[:, 0], p[:, 1])
    assert np.max(np.abs(radius - 0.1)) < 1e-12 and np.max(np.abs(p[:, 2] + 0.5)) < 1e-12
    speed = np.linalg.norm(v, axis=1)
    circle_speed = 2.0 * np.pi * 0.1 / 7.0
    assert np.max(speed) == pytest.approx(circle_speed, rel=1e-6)
    # clockwise from (0, 0.1), as x = r sin(2 pi t / T), y = r cos(2 pi t / T)
    # its first sample: the corner from the G0 is blended within the G64 tolerance
    assert p[0] == pytest.approx([0.0, 0.1, -0.5], abs=2e-4)
    turn = np.unwrap(np.arctan2(p[:, 0], p[:, 1]))
    # one whole turn, the last sample within a period of its end (where it stops)
    # short of it by at most the S-curve stop's travel in one period, j T^3 / 6 (over r)
    period = 1.0 / rate_hz
    last_gap = load_machine_params(config_file('machine.yaml')).path_jerk_max_m_s3 \
        * period ** 3 / 6.0 / 0.1
    assert np.all(np.diff(turn) >= 0.0)
    assert 0.0 <= 2 * np.pi - turn[-1] <= last_gap
    # the G2 block at the circle's speed takes one period plus its S-curve start and stop
    assert 7.0 < (end - start) * 1e-9 < 7.2


def parameter_client(node: Any, ex: Any, target: str) -> Any:
    """A client of another process's node's set_parameters service, once it is there."""
    from rcl_interfaces.srv import SetParameters

    client = node.create_client(SetParameters, f'/{target}/set_parameters')
    assert spin_until(ex, client.service_is_ready, timeout_s=60.0)
    return client


def set_remote(client: Any, ex: Any, name: str, value: Any) -> None:
    """Set a parameter through a :func:`parameter_client`, and wait for the answer."""
    from rcl_interfaces.srv import SetParameters

    future = client.call_async(SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()]))
    assert spin_until(ex, future.done, timeout_s=30.0)
    result = future.result()
    assert result is not None and result.results[0].successful, result


def test_a_feed_override_and_a_hold_mid_run_move_the_run_s_end(tmp_path: Path) -> None:
    """Through bringup: 50 % feed from about 0.3 s, a hold until the program reports the
    tip held (then 0.2 s of sim time more), then a resume: the run goes on until the
    program's end, wherever that moved."""
    program = tmp_path / 'p.ngc'
    program.write_text(PROGRAM)
    domain = unique_domain()
    proc = start_bringup(tmp_path, program, 'retimed', domain, '--composed')
    with ros_context(domain) as (ctx, ex):
        node, now = clock_watch(ctx, ex)
        held = [0.0]  # sim time [s] of the first status that says held (0: none yet)
        slowed = [False]  # a status at the overridden feed has come

        def on_status(msg: DiagnosticArray) -> None:
            values = {kv.key: kv.value for kv in msg.status[0].values}
            slowed[0] = slowed[0] or values.get('feed_scale') == '0.5'
            if values.get('state') == 'held' and not held[0]:
                held[0] = stamp_ns(msg.header.stamp) / 1e9

        node.create_subscription(DiagnosticArray, 'nc/status', on_status, LIVE_QOS)
        # found while the graph starts: a discovery mid-run took longer, on a loaded
        # machine, than the rest of a fast run
        generator = parameter_client(node, ex, 'trajectory_generator')
        assert spin_until(ex, lambda: now[0] >= 0.3, timeout_s=120.0)
        set_remote(generator, ex, 'feed_override', 0.5)
        # the hold once the slower feed is on the path, not after a sim-time wait: a
        # loaded test process answers late, and the program must still be running
        assert spin_until(ex, lambda: slowed[0], timeout_s=60.0)
        set_remote(generator, ex, 'feed_hold', True)
        # held however slowly the machine steps: on the program's own report, not a wait
        assert spin_until(ex, lambda: held[0] > 0.0 and now[0] >= held[0] + 0.2,
                          timeout_s=120.0)
        set_remote(generator, ex, 'feed_hold', False)
        node.destroy_node()
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    bag = tmp_path / 'retimed'
    statuses = messages(bag, '/nc/status')
    values = [{kv.key: kv.value for kv in m.status[0].values} for m in statuses]
    states = messages(bag, '/joint_states')
    # the run ended where the last status said, with the program finished
    assert values[-1]['state'] == 'finished'
    assert int(values[-1]['end_step']) == len(states)
    assert {'0.5'} <= {v['feed_scale'] for v in values}
    assert any(v['state'] == 'held' for v in values)
    planned = load_program_run({'type': 'program', 'file': str(program)}, node_machine(),
                               RATE_HZ)
    assert len(states) > round(planned.end_s * RATE_HZ) + 500  # slower, and it waited
    stamps = [stamp_ns(m.header.stamp) for m in states]
    assert stamps == [round(k * 1e9 / RATE_HZ) for k in range(len(states))]
    assert json.loads(out[out.index('{'):])['warnings'] == []


def payload_digests(bag: Path) -> dict[str, str]:
    """sha256 and count of each data topic's raw payloads (sorted: order-free)."""
    import hashlib

    skip = {'/diagnostics', '/parameter_events', '/rosout'}
    raws: dict[str, list[bytes]] = {}
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic not in skip]
        for connection, _, raw in reader.messages(connections=connections):
            raws.setdefault(connection.topic, []).append(bytes(raw))
    return {t: f'{hashlib.sha256(b"".join(sorted(r))).hexdigest()}:{len(r)}'
            for t, r in sorted(raws.items())}


def test_stopping_the_program_s_generator_mid_run_changes_nothing(
        program_run: dict[str, Any], tmp_path: Path) -> None:
    """SIGSTOP of the trajectory generator (the source of nc/status, which the plant
    waits for) for 3 s of wall time mid-run: every data topic bit-identical."""
    import os
    import shutil
    import signal

    scenario = tmp_path / 'program_scenario.yaml'  # a path of its own marks the processes
    shutil.copy(config_file('program.yaml'), scenario)
    domain = unique_domain()
    proc = start_bringup(tmp_path, program_run['program'], 'stopped', domain,
                         '--scenario', str(scenario))
    with ros_context(domain) as (ctx, ex):
        node, now = clock_watch(ctx, ex)
        assert spin_until(ex, lambda: now[0] >= 0.5, timeout_s=120.0)
        pids = {}
        for entry in (e for e in os.listdir('/proc') if e.isdigit()):
            try:
                argv = Path(f'/proc/{entry}/cmdline').read_bytes().decode().split('\0')
            except OSError:
                continue
            if str(scenario) in argv and 'engraver_ros.nodes.trajectory_generator' in argv:
                pids['trajectory_generator'] = int(entry)
        assert len(pids) == 1, pids
        stopped_at = now[0]
        os.kill(pids['trajectory_generator'], signal.SIGSTOP)
        spin_until(ex, lambda: False, timeout_s=3.0)
        os.kill(pids['trajectory_generator'], signal.SIGCONT)
        node.destroy_node()
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    steps = len(messages(tmp_path / 'stopped', '/joint_states'))
    assert stopped_at < steps / RATE_HZ  # mid-run
    assert payload_digests(tmp_path / 'stopped') == payload_digests(program_run['bag'])


def test_a_feed_override_in_a_file_without_a_program_is_refused() -> None:
    with ros_context() as (ctx, _):
        with pytest.raises(ValueError, match='feed_override and feed_hold need a program'):
            TrajectoryGenerator(context=ctx, parameter_overrides=[
                *machine_overrides(), Parameter('feed_override', value=0.5)])


def test_a_feed_override_from_the_start_plans_the_program_at_that_feed(tmp_path: Path) -> None:
    program = tmp_path / 'p.ngc'
    program.write_text(PROGRAM)
    with ros_context() as (ctx, _):
        node = generator(ctx, program, feed_override=0.5)
        planned = load_program_run({'type': 'program', 'file': str(program)},
                                   node_machine(), RATE_HZ).path
        planned.set_feed_scale(0.0, 0.5)
        assert node.trajectory.duration_s == planned.duration_s
        assert node.last_step == round((planned.duration_s + 0.5) * RATE_HZ)
        node.destroy_node()


def test_the_plant_takes_the_end_only_from_statuses_its_gate_accepts(tmp_path: Path) -> None:
    from engraver_ros.nodes.messages import nc_status_msg
    from engraver_ros.nodes.plant_simulator import PlantSimulator

    program = tmp_path / 'p.ngc'
    program.write_text(PROGRAM)
    with ros_context() as (ctx, _):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *machine_overrides(), Parameter('scenario.trajectory.type', value='program'),
            Parameter('scenario.trajectory.file', value=str(program))])
        planned = load_program_run({'type': 'program', 'file': str(program)},
                                   node_machine(), RATE_HZ)
        assert plant.follows_program and plant.total_steps == round(planned.end_s * RATE_HZ)

        def status(step: int, end: int | None) -> Any:
            return nc_status_msg(round(step * 1e9 / RATE_HZ), 4, 'running', '', 1.0,
                                 str(program), 'x', end, (0.0, 0.0, -0.5))

        plant.on_nc_status(status(0, 3000))
        assert (plant.status_through, plant.total_steps) == (0, 3000)
        for bad in (status(5000, 9000),   # 5 s ahead: beyond the 1 s window
                    status(0, 100),       # not after the last one
                    status(100, 50)):     # an end before its own step
            plant.on_nc_status(bad)
        assert (plant.status_through, plant.total_steps) == (0, 3000)
        dropped = {k: v for k, v in plant.diagnostics.counters.items()
                   if k.startswith('dropped_nc_status')}
        assert dropped == {'dropped_nc_status_out_of_window': 1,
                           'dropped_nc_status_old_stamp': 1,
                           'dropped_nc_status_bad_nc_status': 1}, dropped
        plant.on_nc_status(status(200, None))  # held: no end until the next status
        assert (plant.status_through, plant.total_steps) == (200, None)
        plant.destroy_node()


def test_a_lead_beyond_the_status_window_is_refused_with_a_program(tmp_path: Path) -> None:
    program = tmp_path / 'p.ngc'
    program.write_text(PROGRAM)
    with ros_context() as (ctx, _):
        with pytest.raises(ValueError, match=r'lead_steps \(2000\) must be at most'):
            TrajectoryGenerator(context=ctx, parameter_overrides=[
                *machine_overrides(), Parameter('scenario.trajectory.type', value='program'),
                Parameter('scenario.trajectory.file', value=str(program)),
                Parameter('lead_steps', value=2000)])
