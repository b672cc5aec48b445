"""bag_recorder and the bag package: round trips, sim-time stamps, refusals, SIGTERM, errors."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path

import pytest
import rosutil
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from engraver_ros import __version__
from engraver_ros.bag import (
    BagError,
    BagWriter,
    bag_name,
    read_messages,
    read_metadata,
    read_summary,
)
from engraver_ros.contract import JOINT_NAMES, stamp_ns, step_stamp
from engraver_ros.core import MachineParams
from engraver_ros.nodes.bag_recorder import BagRecorder
from engraver_ros.nodes.messages import joint_reference_msg, joint_state
from engraver_ros.nodes.qos import DATA_QOS
from engraver_ros.nodes.stamps import to_time

REPO = Path(__file__).resolve().parents[2]
N_STATES = 50
N_WRENCHES = 5
GAINS = json.dumps({'kp': 2000.0, 'kd': 6000.0})


def state_values(k: int) -> tuple[list[float], list[float], list[float]]:
    """Positions, velocities, efforts of the k-th test JointState (not round in binary)."""
    return ([0.4 + 1e-3 * k, 0.41 - 1e-3 * k, 1.0 / 3.0 + k],
            [0.1 * k, -0.2 * k, 0.3],
            [1000.0 / 7.0 * k, -92.77, 180.97 + k])


def overrides(tmp_path: Path, storage: str, topics: list[str]) -> list[Parameter]:
    return [Parameter('output_dir', value=str(tmp_path)),
            Parameter('bag_name', value=f'round_trip_{storage}'),
            Parameter('storage', value=storage),
            Parameter('topics', value=topics),
            Parameter('run.law', value='computed_torque'),
            Parameter('run.scenario', value='paper_simulation'),
            Parameter('run.seed', value=7),
            Parameter('run.gains_json', value=GAINS),
            Parameter('rate_hz', value=500.0),
            Parameter('use_sim_time', value=True)]


def record_round_trip(tmp_path: Path, storage: str) -> Path:
    """Publish N_STATES states at sim time 5 s and N_WRENCHES wrenches at 5.75 s into a
    bag_recorder; the bag written."""
    topics = ['joint_states', 'disturbance/applied', '/clock']
    with rosutil.ros_context() as (context, executor):
        source = Node('bag_source', context=context)
        recorder = BagRecorder(context=context,
                               parameter_overrides=overrides(tmp_path, storage, topics),
                               process_args=['bag_recorder', '--ros-args', '--params-file',
                                             'a.yaml', '--params-file', 'b.yaml'])
        executor.add_node(source)
        executor.add_node(recorder)
        states = source.create_publisher(JointState, 'joint_states', DATA_QOS)
        wrenches = source.create_publisher(WrenchStamped, 'disturbance/applied',
                                           DATA_QOS)
        clock = source.create_publisher(Clock, '/clock', DATA_QOS)
        assert rosutil.spin_until(executor, lambda: states.get_subscription_count() >= 1
                                  and wrenches.get_subscription_count() >= 1
                                  and clock.get_subscription_count() >= 1)
        # the recorder's own /clock reader is the only one: rclpy's TimeSource reader (a
        # second delivery of every /clock) is gone; the stamps come from the recorded one
        rosutil.spin_until(executor, lambda: False, timeout_s=0.3)
        assert clock.get_subscription_count() == 1

        clock.publish(Clock(clock=to_time(5_000_000_000)))
        assert rosutil.spin_until(executor, lambda: recorder.counts.get('/clock') == 1)
        for k in range(N_STATES):
            states.publish(joint_state(step_stamp(k, 500.0), *state_values(k)))
        assert rosutil.spin_until(
            executor, lambda: recorder.counts.get('/joint_states') == N_STATES)

        clock.publish(Clock(clock=to_time(5_750_000_000)))
        assert rosutil.spin_until(executor, lambda: recorder.counts.get('/clock') == 2)
        for k in range(N_WRENCHES):
            msg = WrenchStamped()
            msg.header.frame_id = 'tool_tip'
            msg.header.stamp = to_time(k)
            msg.wrench.force.x = 1000.0 * k + 0.125
            msg.wrench.torque.z = -0.1 * k
            wrenches.publish(msg)
        assert rosutil.spin_until(
            executor, lambda: recorder.counts.get('/disturbance/applied') == N_WRENCHES
            and recorder.counts.get('/clock') == 2)
        bag = recorder.bag_path
        recorder.close()
        recorder.close()  # idempotent
        recorder.destroy_node()
        source.destroy_node()
    return bag


def check_round_trip_summary(bag: Path, storage: str) -> None:
    """The round trip's counts, types, end stamp and custom_data."""
    summary = read_summary(bag)
    assert summary.storage == storage
    assert summary.counts == {'/clock': 2, '/joint_states': N_STATES,
                              '/disturbance/applied': N_WRENCHES}
    assert summary.types == {'/clock': 'rosgraph_msgs/msg/Clock',
                             '/joint_states': 'sensor_msgs/msg/JointState',
                             '/disturbance/applied': 'geometry_msgs/msg/WrenchStamped'}
    assert summary.end_ns == 5_750_000_000
    assert summary.duration_ns == summary.end_ns - summary.start_ns
    assert summary.custom_data['engraver_ros.version'] == __version__
    assert {k: summary.custom_data[k] for k in
            ('law', 'scenario', 'seed', 'rate_hz', 'mode', 'gains', 'params_files')} == {
        'law': 'computed_torque', 'scenario': 'paper_simulation', 'seed': '7',
        'rate_hz': '500.0', 'mode': 'lockstep', 'gains': GAINS,
        'params_files': 'a.yaml,b.yaml'}
    started = datetime.strptime(summary.custom_data['started_utc'], '%Y-%m-%dT%H:%M:%S.%fZ')
    assert abs(started.replace(tzinfo=UTC) - datetime.now(UTC)) < timedelta(minutes=5)


def check_round_trip_messages(bag: Path) -> None:
    """The round trip's messages: values exact, receive stamps in sim time."""
    decoded = read_messages(bag, 'joint_states')
    assert len(decoded) == N_STATES
    for k, (stamp, msg) in enumerate(decoded):
        assert stamp == 5_000_000_000  # receive time in sim time, not the header stamp
        assert stamp_ns(msg.header.stamp) == step_stamp(k, 500.0)
        assert list(msg.name) == list(JOINT_NAMES)
        positions, velocities, efforts = state_values(k)
        assert [float(v) for v in msg.position] == positions
        assert [float(v) for v in msg.velocity] == velocities
        assert [float(v) for v in msg.effort] == efforts
    decoded = read_messages(bag, '/disturbance/applied')
    assert [stamp for stamp, _ in decoded] == [5_750_000_000] * N_WRENCHES
    assert [m.wrench.force.x for _, m in decoded] == [1000.0 * k + 0.125
                                                      for k in range(N_WRENCHES)]
    assert [m.wrench.torque.z for _, m in decoded] == [-0.1 * k for k in range(N_WRENCHES)]
    assert {m.header.frame_id for _, m in decoded} == {'tool_tip'}
    clocks = [stamp_ns(m.clock) for _, m in read_messages(bag, '/clock')]
    assert clocks == [5_000_000_000, 5_750_000_000]


@pytest.mark.graph
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_with_sim_time_stamps(tmp_path: Path, storage: str) -> None:
    """Published values come back exactly, stamped with the sim time of /clock."""
    bag = record_round_trip(tmp_path, storage)
    assert bag == tmp_path / f'round_trip_{storage}'
    check_round_trip_summary(bag, storage)
    check_round_trip_messages(bag)


def test_refuses_bad_configuration(tmp_path: Path) -> None:
    """Unknown topics, a bag that exists, bad JSON or storage: the node does not start."""
    with rosutil.ros_context() as (context, _):
        def make(**values: object) -> BagRecorder:
            params = {'output_dir': str(tmp_path), 'bag_name': 'b', **values}
            return BagRecorder(context=context, parameter_overrides=[
                Parameter(k, value=v) for k, v in params.items()])

        with pytest.raises(ValueError, match='unknown topic no_such_topic'):
            make(topics=['joint_states', 'no_such_topic'])
        with pytest.raises(ValueError, match='run.gains_json'):
            make(**{'run.gains_json': '{kp: 1'})
        with pytest.raises(ParameterException, match='storage'):
            make(storage='rosbag1')
        with pytest.raises(ValueError, match='run.replaced: plant_simulator cannot be'):
            make(**{'run.replaced': 'controller,plant_simulator'})
        assert not (tmp_path / 'b').exists()
        (tmp_path / 'b').mkdir()
        with pytest.raises(BagError, match=str(tmp_path / 'b')):
            make(topics=['joint_states'])


@pytest.mark.graph
def test_qos_adapts_to_the_publishers_and_a_mismatch_is_an_error(tmp_path: Path) -> None:
    """As rosbag2: a topic is read with what its first publishers offer (a plain rclpy
    publisher: reliable volatile; a sensor-data one: best effort), so both are recorded; a
    later publisher that offers less than the reader asks is counted and reported."""
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    topics = ['joint_reference', 'joint_states', 'sensors/tip_displacement']
    with rosutil.ros_context() as (context, executor):
        source = Node('user_node', context=context)
        recorder = BagRecorder(context=context, parameter_overrides=[
            Parameter('output_dir', value=str(tmp_path)), Parameter('bag_name', value='q'),
            Parameter('topics', value=topics)])
        executor.add_node(source)
        executor.add_node(recorder)
        # a user's IK with rclpy's default QoS (the graph's writer is transient local)
        plain = source.create_publisher(JointTrajectory, 'joint_reference',
                                        QoSProfile(depth=10))
        graph = source.create_publisher(JointState, 'joint_states', DATA_QOS)
        assert rosutil.spin_until(executor, lambda: plain.get_subscription_count() == 1
                                  and graph.get_subscription_count() == 1)
        for k in range(5):
            plain.publish(joint_reference_msg(k * 1_000_000, ([float(k)] * 5,) * 3))
            graph.publish(joint_state(k * 1_000_000, [0.4] * 5, [0.0] * 5))
        assert rosutil.spin_until(executor, lambda: recorder.counts.get(
            '/joint_reference') == 5 and recorder.counts.get('/joint_states') == 5)
        values = recorder.diagnostics.values
        assert values['qos /joint_reference'] == 'reliable volatile'
        assert 'qos /joint_states' not in values  # transient local, as the graph's writers
        assert recorder.diagnostics.counters['qos_adapted'] == 1
        # a best-effort publisher on a topic already read reliable: never delivered to
        # the recorder, and said so (not a DDS warning in one log only)
        late = source.create_publisher(JointState, 'joint_states',
                                       qos_profile_sensor_data)
        assert rosutil.spin_until(
            executor, lambda: recorder.diagnostics.counters.get('incompatible_qos', 0) >= 1)
        assert recorder.diagnostics.level == 'ERROR'
        assert 'incompatible QoS on joint_states' in recorder.diagnostics.message
        assert 'reliability' in recorder.diagnostics.message
        # what to change, for bringup to print at once
        assert 'publish it reliable' in recorder.diagnostics.values[
            'first incompatible_qos joint_states']
        del late
        recorder.close()
        recorder.destroy_node()
        source.destroy_node()
    assert read_summary(tmp_path / 'q').counts == {'/joint_reference': 5,
                                                   '/joint_states': 5}


@pytest.mark.graph
def test_unknown_topic_is_a_one_line_error(tmp_path: Path) -> None:
    """The executable exits with code 2 and one line naming the topic."""
    proc = subprocess.run(
        [sys.executable, '-m', 'engraver_ros.nodes.bag_recorder', '--ros-args',
         '-p', f'output_dir:={tmp_path}', '-p', 'topics:=[joint_states, no_such_topic]'],
        cwd=REPO, env=rosutil.isolated_env(rosutil.unique_domain()), capture_output=True,
        text=True, timeout=30)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'no_such_topic' in lines[0], proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.graph
def test_sigterm_mid_run_leaves_a_readable_bag(tmp_path: Path) -> None:
    """A recorder process stopped by SIGTERM finalizes its bag with every message."""
    domain = rosutil.unique_domain()
    log = (tmp_path / 'recorder.log').open('w')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'engraver_ros.nodes.bag_recorder', '--ros-args',
         '-p', f'output_dir:={tmp_path}', '-p', 'bag_name:=x', '-p', 'topics:=[joint_states]'],
        cwd=REPO, env=rosutil.isolated_env(domain), stdout=log, stderr=subprocess.STDOUT)
    try:
        counts: dict[str, str] = {}

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for status in msg.status:
                if status.hardware_id == 'bag_recorder':
                    counts.update({kv.key: kv.value for kv in status.values})

        with rosutil.ros_context(domain) as (context, executor):
            node = Node('bag_source', context=context)
            executor.add_node(node)
            node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
            pub = node.create_publisher(JointState, 'joint_states', DATA_QOS)
            assert rosutil.spin_until(executor, lambda: node.count_subscribers(
                'joint_states') >= 1, timeout_s=15.0), 'recorder did not subscribe'
            for k in range(20):
                pub.publish(joint_state(k, *state_values(k)))
            assert rosutil.spin_until(
                executor, lambda: counts.get('messages /joint_states') == '20',
                timeout_s=20.0), counts
            node.destroy_node()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
    output = (tmp_path / 'recorder.log').read_text()
    assert 'Traceback' not in output and 'closed, 20 messages' in output, output
    summary = read_summary(tmp_path / 'x')
    assert summary.counts == {'/joint_states': 20}, output
    assert summary.storage == 'mcap'
    decoded = read_messages(tmp_path / 'x', 'joint_states')
    assert [list(m.position) for _, m in decoded] == [state_values(k)[0] for k in range(20)]
    assert [stamp for stamp, _ in decoded] == sorted(stamp for stamp, _ in decoded)
    # wall time: the stamps are of today, not sim time zero
    assert abs(decoded[0][0] / 1e9 - time.time()) < 300


@pytest.mark.graph
def test_bag_metadata_holds_what_the_nodes_reported(tmp_path: Path) -> None:
    """The plant's first /diagnostics report goes into custom_data (also the provisional
    metadata.yaml while open); a given run.* parameter that differs is named; no
    controller report: missing_reports names it, and its keys are not set."""
    machine = json.dumps(MachineParams().as_parameters())
    disturbance = json.dumps({'type': 'uniform_random', 'min_n': 0.0, 'max_n': 1000.0,
                              'direction': [1.0, 0.0, 0.0], 'hold_s': 0.1, 'seed': 4})

    def report(name: str, node: str, values: dict[str, str]) -> DiagnosticArray:
        status = DiagnosticStatus(name=f'engraver_ros: {name}', hardware_id=node)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        return DiagnosticArray(status=[status])

    plant_values = {'steps': '0', 'machine_json': machine, 'disturbance_json': disturbance,
                    'scenario': 'graph_test', 'duration_s': '0.3', 'rate_hz': '1000.0',
                    'mode': 'lockstep'}
    with rosutil.ros_context() as (context, executor):
        source = Node('plant_simulator', context=context)
        recorder = BagRecorder(context=context, parameter_overrides=[
            Parameter('output_dir', value=str(tmp_path)), Parameter('bag_name', value='r'),
            Parameter('run.scenario', value='paper_simulation')])
        executor.add_node(source)
        executor.add_node(recorder)
        pub = source.create_publisher(DiagnosticArray, '/diagnostics', 10)
        assert rosutil.spin_until(executor, lambda: pub.get_subscription_count() >= 1)
        # another namespace's controller is not this graph's
        pub.publish(report('/other/controller', 'controller',
                           {'law': 'pd', 'gains_json': '{}', 'model_json': '{}'}))
        pub.publish(report('/plant_simulator', 'plant_simulator', plant_values))
        pub.publish(report('/plant_simulator', 'plant_simulator',
                           {**plant_values, 'scenario': 'later'}))  # the first one is kept
        assert rosutil.spin_until(
            executor, lambda: recorder.counts.get('/diagnostics', 0) >= 3)
        provisional = read_metadata(recorder.bag_path)['custom_data']
        assert provisional['machine'] == machine and provisional['seed'] == '4'
        bag = recorder.bag_path
        recorder.destroy_node()
        source.destroy_node()
    custom = read_summary(bag).custom_data
    assert json.loads(custom['machine']) == MachineParams().as_parameters()
    assert json.loads(custom['disturbance'])['type'] == 'uniform_random'
    assert (custom['seed'], custom['scenario'], custom['duration_s']) == ('4', 'graph_test',
                                                                          '0.3')
    assert custom['run_parameters_disagree'] == 'scenario'
    assert custom['missing_reports'] == 'controller'
    assert not {'law', 'gains', 'controller_model'} & set(custom), custom


def test_bag_errors_name_the_path(tmp_path: Path) -> None:
    """A missing path, a folder or file that is not a bag, an empty bag: BagError."""
    missing = tmp_path / 'missing'
    with pytest.raises(BagError, match=f'{missing}.*does not exist'):
        read_summary(missing)
    with pytest.raises(BagError, match=str(missing)):
        read_messages(missing, 'joint_states')
    folder = tmp_path / 'folder'
    folder.mkdir()
    (folder / 'notes.txt').write_text('not a bag')
    with pytest.raises(BagError, match=f'{folder} is not a bag'):
        read_summary(folder)
    with pytest.raises(BagError, match=f'{folder / "notes.txt"} is not a bag'):
        read_summary(folder / 'notes.txt')
    (folder / 'metadata.yaml').write_text('just: [text')
    with pytest.raises(BagError, match=str(folder)):
        read_summary(folder)

    empty = BagWriter(tmp_path / 'empty', 'sqlite3', {'law': 'pd'})
    empty.close()
    empty.close()
    with pytest.raises(BagError, match=f'{tmp_path / "empty"} is empty'):
        read_summary(tmp_path / 'empty')
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'empty')
    with pytest.raises(ValueError, match='storage'):
        BagWriter(tmp_path / 'other', 'rosbag1')


def test_bag_writer_counts_and_topics(tmp_path: Path) -> None:
    """Raw CDR bytes in, decoded messages out; a topic keeps its type; topics named."""
    store = get_typestore(Stores.ROS2_JAZZY)
    clock = store.types['rosgraph_msgs/msg/Clock']
    stamp = store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=500_000_000)
    raw = bytes(store.serialize_cdr(clock(clock=stamp), 'rosgraph_msgs/msg/Clock'))
    writer = BagWriter(tmp_path / 'w', custom_data={'law': 'pd'})
    writer.write('/clock', 'rosgraph_msgs/msg/Clock', 10, raw)
    writer.write('/clock', 'rosgraph_msgs/msg/Clock', 20, raw)
    assert writer.counts == {'/clock': 2}
    with pytest.raises(BagError, match='/clock has type rosgraph_msgs/msg/Clock'):
        writer.write('/clock', 'sensor_msgs/msg/JointState', 30, raw)
    writer.close()
    with pytest.raises(BagError, match='closed'):
        writer.write('/clock', 'rosgraph_msgs/msg/Clock', 40, raw)
    summary = read_summary(tmp_path / 'w')
    assert (summary.start_ns, summary.end_ns, summary.duration_ns) == (10, 20, 10)
    assert summary.custom_data == {'law': 'pd'} and summary.message_count == 2
    assert [stamp_ns(m.clock) for _, m in read_messages(tmp_path / 'w', 'clock')] == [
        1_500_000_000] * 2
    with pytest.raises(BagError, match='no topic joint_states'):
        read_messages(tmp_path / 'w', 'joint_states')


def test_bag_name_format_and_sanitizing() -> None:
    when = datetime(2025, 3, 4, 5, 6, 7, 890, tzinfo=UTC)
    assert bag_name('computed_torque', 'paper_simulation', when) == (
        '20250304T050607Z_computed_torque_paper_simulation')
    # aware times are converted to UTC, naive ones are taken as UTC
    local = when.astimezone(timezone(timedelta(hours=8)))
    assert bag_name('pd', 'x', local) == '20250304T050607Z_pd_x'
    assert bag_name('pd', 'x', when.replace(tzinfo=None)) == '20250304T050607Z_pd_x'
    assert bag_name('pd gravity/comp', 'exp 1.5 kN:ü', when) == (
        '20250304T050607Z_pd_gravity_comp_exp_1.5_kN__')
    assert bag_name('', '', when) == '20250304T050607Z'
    assert bag_name('pd', '../..', when) == '20250304T050607Z_pd_.._..'
