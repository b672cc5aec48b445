"""Faults injected into running lockstep graphs: the bag stays what a clean run records.

Every faulted run here is the real graph (six processes). A clean bringup run is the
reference (its six nodes in one process; the concurrent test's six-process run equals it):
it equals the core loop (`simulate`) bit for bit, and each faulted run must give the same
bytes on every data topic (per-topic sha256 of the raw payloads), apart from the messages
the test injected itself.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import signal
import struct
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from rosutil import (
    circle_scenario,
    isolated_env,
    node_pids,
    ros_context,
    run_file_text,
    spin_until,
    stop_in_order,
    unique_domain,
)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from engraver_ros.analysis import last_status, run_metrics
from engraver_ros.bag import read_messages
from engraver_ros.contract import stamp_ns, step_of, step_stamp
from engraver_ros.core import (
    TipSample,
    load_controller_config,
    load_machine_params,
    load_scenario,
    simulate,
)
from engraver_ros.launcher import NODES, node_commands
from engraver_ros.launcher.processes import tail
from engraver_ros.nodes.messages import joint_reference_msg, joint_state, tip_reference_msg
from engraver_ros.nodes.qos import DATA_QOS, REFERENCE_QOS
from engraver_ros.paths import config_file

#: Every test here runs ROS 2 nodes (``-m "not graph"`` leaves them out).
pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]
DURATION_S = 1.2
STEPS = round(DURATION_S * 1000)
FAR_S = 1000.0  # a far-future stamp [s]
FAR_NS = round(FAR_S * 1e9)

SCENARIO = circle_scenario('fault_test', DURATION_S)

#: Topics whose every byte is fixed by the scenario in lockstep.
DATA_TOPICS = ('/clock', '/joint_states', '/rod_forces/command', '/tip/state',
               '/disturbance/applied', '/tip/reference', '/joint_reference',
               '/sensors/rod_1/wrench', '/sensors/rod_2/wrench', '/sensors/rod_3/wrench',
               '/sensors/tip_displacement')

#: Topics with one message per plant step.
PER_STEP = ('/joint_states', '/rod_forces/command', '/tip/state', '/disturbance/applied',
            '/sensors/rod_1/wrench', '/sensors/tip_displacement')

#: The nodes whose drops of each injected topic the injection test counts.
COUNTING_READERS = {'joint_states': ('controller', 'sensor_node'),
                    'joint_reference': ('controller',),
                    'tip/reference': ('inverse_kinematics',),
                    'rod_forces/command': ('plant_simulator',),
                    '/clock': ('trajectory_generator', 'bag_recorder'),
                    'disturbance/wrench': ('plant_simulator',)}

#: A flood's joint positions [m]: distinct from any state of the run.
FLOOD_POSITIONS = [0.0, 0.0, 0.3, 0.3, 0.3]


def write_scenario(folder: Path) -> Path:
    path = folder / 'fault_test.yaml'
    path.write_text(SCENARIO)
    return path


def digests(bag: Path | str, keep: Callable[[str, Any], bool] | None = None
            ) -> dict[str, str]:
    """sha256 and count of each data topic's raw payloads (sorted: order-free)."""
    raws: dict[str, list[bytes]] = defaultdict(list)
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic in DATA_TOPICS]
        for connection, _, raw in reader.messages(connections=connections):
            if keep is None or keep(connection.topic,
                                    reader.deserialize(raw, connection.msgtype)):
                raws[connection.topic].append(bytes(raw))
    return {t: f'{hashlib.sha256(b"".join(sorted(r))).hexdigest()}:{len(r)}'
            for t, r in sorted(raws.items())}


def bag_arrays(bag: Path | str) -> dict[str, np.ndarray]:
    """The rod states and commands of a bag, in stamp order."""
    out: dict[str, list[list[float]]] = defaultdict(list)
    with AnyReader([Path(bag)]) as reader:
        for topic, fields in (('/joint_states', ('position', 'velocity', 'effort')),
                              ('/rod_forces/command', ('effort',))):
            connections = [c for c in reader.connections if c.topic == topic]
            msgs = sorted((reader.deserialize(raw, c.msgtype) for c, _, raw
                           in reader.messages(connections=connections)),
                          key=lambda m: stamp_ns(m.header.stamp))
            for name in fields:
                out[f'{topic}.{name}'] = [list(getattr(m, name)) for m in msgs]
    return {k: np.array(v) for k, v in out.items()}


def start_bringup(folder: Path, name: str, env: dict[str, str],
                  scenario: Path | None = None, *extra: str) -> subprocess.Popen[str]:
    scenario = scenario or write_scenario(folder)
    return subprocess.Popen(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(scenario),
         '--params-file', 'computed_torque.yaml', '--output-dir', str(folder), '--name', name,
         '--quiet', '--json', '--timeout-s', '240', *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)


def finish(proc: subprocess.Popen[str]) -> dict[str, Any]:
    """bringup's JSON, with ``faults`` reduced to the non-zero counters."""
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, out + err
    result = json.loads(out[out.index('{'):])
    result['faults'] = {node: nonzero for node, counters in result['faults'].items()
                        if (nonzero := {k: v for k, v in counters.items() if v})}
    return result


def command_stamps(bag: Path, topic: str = 'rod_forces/command') -> list[tuple[int, Any]]:
    """(stamp [ns], message) of every rod_forces/command in the bag (or of ``topic``)."""
    return [(stamp_ns(m.header.stamp), m) for _, m in read_messages(bag, topic)]


class Watch:
    """Follows the plant's status on /diagnostics (sim time, finished) in the test."""

    def __init__(self, ctx: Any, ex: Any) -> None:
        self.node = Node('fault_watch', context=ctx)
        ex.add_node(self.node)
        self.sim_time_s = 0.0
        self.finished = False
        #: the plant's status message when it ends the run as failed ('' until then)
        self.failure = ''
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 100)

    def on_diag(self, msg: Any) -> None:
        for status in msg.status:
            if status.hardware_id != 'plant_simulator':
                continue
            for kv in status.values:
                if kv.key == 'sim_time_s':
                    self.sim_time_s = float(kv.value)
            self.finished = self.finished or status.message.startswith('finished')
            if status.message.startswith('failed') and not self.failure:
                self.failure = status.message


@contextmanager
def watching(domain: int) -> Iterator[tuple[Any, Any, Watch]]:
    with ros_context(domain) as (ctx, ex):
        watch = Watch(ctx, ex)
        try:
            yield ctx, ex, watch
        finally:
            watch.node.destroy_node()


def watch_steps(node: Node, far: int) -> dict[str, int]:
    """The newest stamp of the plant's states and of the controller's commands that
    ``node`` receives (the injected far-future and flood messages left out) [ns]."""
    seen = {'state': -1, 'command': -1}

    def note(key: str, flood: bool) -> Callable[[Any], None]:
        def take(msg: Any) -> None:
            stamp = stamp_ns(msg.header.stamp)
            if stamp < far and not (flood and list(msg.position) == FLOOD_POSITIONS):
                seen[key] = max(seen[key], stamp)
        return take

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointState, 'joint_states', note('state', True), qos)
    node.create_subscription(JointState, 'rod_forces/command', note('command', False), qos)
    return seen


def hold_answered(ex: Any, plant: int, seen: dict[str, int], quiet_s: float = 0.5) -> None:
    """With the plant stopped: wait until its newest state has its command and nothing
    new has come for ``quiet_s``; a state the stopped plant still has to resend is let
    through by letting it run a moment (0.1 s) and stopping it again."""
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        before = dict(seen)
        wait(ex, quiet_s)
        if seen == before and seen['state'] >= 0 and seen['command'] == seen['state']:
            return
        if seen == before:  # no progress: the plant may hold a state to resend
            os.kill(plant, signal.SIGCONT)
            wait(ex, 0.1)
            os.kill(plant, signal.SIGSTOP)
    raise AssertionError(f'the plant\'s newest state was never answered: {seen}')


def wait(ex: Any, seconds: float) -> None:
    spin_until(ex, lambda: False, timeout_s=seconds)


@pytest.fixture(scope='module')
def clean(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A clean run: its bag, digests and metrics. The six nodes in one process
    (--composed, a third of the CPU): the concurrent test's six-process run equals it on
    every data topic, so every faulted run here is compared with both at once."""
    folder = tmp_path_factory.mktemp('clean')
    result = finish(start_bringup(folder, 'clean', isolated_env(unique_domain()), None,
                                  '--composed'))
    return {'bag': Path(result['bag']), 'digests': digests(result['bag']), 'result': result}


def test_clean_run_equals_the_core_loop_bit_for_bit(clean: dict[str, Any]) -> None:
    scenario = load_scenario(write_scenario(clean['bag'].parent))
    machine = load_machine_params(config_file('machine.yaml'))
    law = load_controller_config(config_file('computed_torque.yaml')).make_law(machine)
    core = simulate(machine, law, scenario.make_trajectory(
        start_m=(0.0, 0.0, -(machine.home_zp_m + machine.tool_length_m))), DURATION_S,
        disturbance=scenario.make_disturbance())
    bag = bag_arrays(clean['bag'])
    # five joints: the gantry clamped at home (head_only), then the rods
    for key in ('/joint_states.position', '/joint_states.velocity', '/joint_states.effort',
                '/rod_forces/command.effort'):
        np.testing.assert_array_equal(bag[key][:, :2], 0.0)
    np.testing.assert_array_equal(bag['/joint_states.position'][:, 2:], core.rod_lengths)
    np.testing.assert_array_equal(bag['/joint_states.velocity'][:, 2:], core.rod_rates)
    np.testing.assert_array_equal(bag['/rod_forces/command.effort'][:, 2:], core.rod_forces)
    # the state's effort is the force applied over the period before it
    np.testing.assert_array_equal(bag['/joint_states.effort'][1:, 2:], core.rod_forces[:-1])
    counts = {t: int(d.split(':')[1]) for t, d in clean['digests'].items()}
    for topic in PER_STEP:
        assert counts[topic] == STEPS, topic
    assert counts['/clock'] == STEPS + 1  # and the final one
    assert clean['result']['faults'] == {}
    assert clean['result']['warnings'] == []


def test_sigstop_of_every_other_node_mid_run_changes_nothing(
        clean: dict[str, Any], tmp_path: Path) -> None:
    """Each non-plant node stopped for 3 s of wall time in turn: the same bag."""
    domain = unique_domain()
    scenario = write_scenario(tmp_path)
    proc = start_bringup(tmp_path, 'stopped', isolated_env(domain), scenario)
    stopped_at: dict[str, float] = {}
    with watching(domain) as (_, ex, watch):
        # /clock, not the 2 Hz status, which may show 0.05 s when the run is far on
        clock = [0.0]
        watch.node.create_subscription(Clock, '/clock', lambda m: clock.__setitem__(
            0, m.clock.sec + m.clock.nanosec * 1e-9), 10)
        assert spin_until(ex, lambda: clock[0] >= 0.05, timeout_s=90.0)
        pids = node_pids(str(scenario))
        assert len(pids) == 6, pids
        # the controller, then the inverse kinematics (each halts the plant, at once or
        # when the references run out), then the trajectory generator with the sensors
        # and the recorder (the plant runs on for the references it has, the sensors and
        # the recorder fall behind): a group alone after the plant's end would not be
        # mid-run
        for group in (('controller',), ('inverse_kinematics',),
                      ('trajectory_generator', 'sensor_node', 'bag_recorder')):
            assert not watch.finished
            for name in group:
                stopped_at[name] = clock[0]
                os.kill(pids[name], signal.SIGSTOP)
            wait(ex, 3.0)
            for name in group:
                os.kill(pids[name], signal.SIGCONT)
    result = finish(proc)
    assert all(t < DURATION_S for t in stopped_at.values()), stopped_at
    assert digests(result['bag']) == clean['digests']
    # the stalls were seen and reported, and nothing was substituted
    plant = result['faults']['plant_simulator']
    assert plant['late_commands'] >= 1, plant  # the controller's stop at least
    assert 'braked_steps' not in plant
    assert 'zero_commands' not in result['faults'].get('controller', {})


def check_the_restarted_commands(folder: Path) -> None:
    """The commands of the restart test's run in ``folder``, on the wire and applied.

    From the step the plant waited at for the restarted controller on, every command is in
    the bag. Before it, the killed controller's commands that the recorder had not received
    yet went with its process (a SIGKILLed writer cannot resend); the plant's copy
    (rod_forces/received) has them all, and the account is taken from it: every step's
    command applied. Extra commands, never applied: the joining controller may answer an
    older state of the plant's history first (the plant drops it as stale, counted), and
    the killed one's last command may have reached the recorder but not the plant.
    """
    # The wait that matters is the restarted controller's: not one at the start (a loaded
    # start can make the plant wait at t = 0), nor a command of the killed controller's
    # that came late. It is the first at or after the restarted controller's first
    # command (its law_since_step; an older state of the burst answered first is before).
    first = int(last_status(folder / 'restarted', 'controller')['law_since_step'])
    waits = [round(float(t) * 1000) for t in re.findall(
        r'waiting for rod_forces/command stamped t = ([0-9.]+) s',
        (folder / 'plant_simulator.log').read_text())]
    resumes = [k for k in waits if k >= first]
    assert resumes, f'the plant reported no wait for the restarted controller: {waits}'
    resume = resumes[0]
    stamps = [stamp for stamp, _ in command_stamps(folder / 'restarted')]
    missing = sorted(set(range(STEPS)) - {step_of(s, 1000.0) for s in stamps})
    assert all(k < resume for k in missing), missing[-5:]
    received = [stamp for stamp, _ in command_stamps(folder / 'restarted',
                                                     'rod_forces/received')]
    assert {step_of(s, 1000.0) for s in received} == set(range(STEPS))
    metrics = run_metrics(folder / 'restarted')
    account = metrics['commands']
    assert account['applied'] + account['unverified'] == STEPS
    assert account['received'] == len(received)
    extra = len(received) - STEPS
    assert extra == account['not_applied']
    assert metrics['faults']['plant_simulator'].get('dropped_stale_command', 0) == extra
    print(f'{len(missing)} commands of the killed controller never reached the recorder, '
          f'all in the plant\'s copy; {extra} extra commands never applied')


def test_a_restarted_controller_resumes_lockstep(clean: dict[str, Any], tmp_path: Path) -> None:
    """The graph by hand (six processes, as six terminals); the controller is killed
    mid-run and started again: lockstep resumes and the bag is the clean one."""
    domain = unique_domain()
    env = isolated_env(domain)
    scenario = write_scenario(tmp_path)
    run_file = tmp_path / 'run.yaml'
    run_file.write_text(run_file_text(tmp_path, 'restarted', 'fault_test'))
    files = [config_file('machine.yaml'), config_file('computed_torque.yaml'), scenario]
    commands = node_commands(files, run_file, None, 1000.0, 'lockstep', None)
    logs = {name: open(tmp_path / f'{name}.log', 'wb') for name in commands}
    procs = {name: subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT,
                                    env=env, cwd=REPO) for name, cmd in commands.items()}
    try:
        with watching(domain) as (_, ex, watch):
            # /clock, not the 2 Hz status: on a fast machine the run was over before a
            # status showed 0.3 s; the controller is halted at once (SIGSTOP), then killed
            clock = [0.0]
            watch.node.create_subscription(Clock, '/clock', lambda m: clock.__setitem__(
                0, m.clock.sec + m.clock.nanosec * 1e-9), 10)
            assert spin_until(ex, lambda: clock[0] >= 0.3, timeout_s=90.0)
            procs['controller'].send_signal(signal.SIGSTOP)
            procs['controller'].send_signal(signal.SIGKILL)
            procs['controller'].wait()
            wait(ex, 1.0)
            killed_at = watch.sim_time_s
            procs['controller'] = subprocess.Popen(
                commands['controller'], stdout=logs['controller'], stderr=subprocess.STDOUT,
                env=env, cwd=REPO)
            ended = spin_until(ex, lambda: watch.finished or bool(watch.failure),
                               timeout_s=120.0)
            assert ended and not watch.failure, (watch.failure or 'not finished') + '\n' + \
                '\n'.join(f'{name}.log:\n{tail(tmp_path / f"{name}.log", 12)}'
                          for name in NODES)
            wait(ex, 2.0)  # the recorder catches up
        assert stop_in_order(procs) == dict.fromkeys(NODES, 0)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
        for f in logs.values():
            f.close()
    assert killed_at < DURATION_S
    joined = float(last_status(tmp_path / 'restarted', 'controller')['first_command_after_s'])
    print(f'the restarted controller answered {joined:.3f} s after it was up')
    # Every step answered (one state each, its applied force in joint_states.effort), the
    # references untouched.
    got = digests(tmp_path / 'restarted')
    for topic in DATA_TOPICS:
        if topic != '/rod_forces/command':
            assert got[topic].split(':')[1] == clean['digests'][topic].split(':')[1], topic
    for topic in ('/clock', '/tip/reference', '/joint_reference'):
        assert got[topic] == clean['digests'][topic], topic
    check_the_restarted_commands(tmp_path)
    # The new controller warm-starts its model's forward kinematics (Newton, residual
    # < 1e-13 m in rod length) from home instead of from the last pose: its commands may
    # differ from the uninterrupted run's by that residual times the law's stiffness,
    # about 1e-13 m * kp 2000 1/s^2 * 100 kg = 2e-8 N, and the states by round-off.
    restarted, uninterrupted = bag_arrays(tmp_path / 'restarted'), bag_arrays(clean['bag'])
    np.testing.assert_allclose(restarted['/joint_states.effort'],  # the applied forces
                               uninterrupted['/joint_states.effort'], rtol=0, atol=2e-8)
    np.testing.assert_allclose(restarted['/joint_states.position'],
                               uninterrupted['/joint_states.position'], rtol=0, atol=1e-12)
    np.testing.assert_allclose(restarted['/joint_states.velocity'],
                               uninterrupted['/joint_states.velocity'], rtol=0, atol=1e-12)


def inject(pubs: dict[str, Any], nan_step: int) -> None:
    """A far-future stamp on every input, a NaN tip reference at ``nan_step`` and a 1e12 N
    push, each delivered (the plant reads some of them)."""
    far = FAR_NS
    home = [0.0, 0.0, 0.3751, 0.3751, 0.3751]
    sample = TipSample(0.0, np.array([0.0, 0.1, -0.5]), np.zeros(3), np.zeros(3))
    nan_sample = TipSample(0.0, np.array([0.0, math.nan, -0.5]), np.zeros(3), np.zeros(3))
    pubs['joint_states'].publish(joint_state(far, home, [0.0] * 5, [0.0] * 5))
    pubs['joint_reference'].publish(joint_reference_msg(far, (home, [0.0] * 5, [0.0] * 5)))
    pubs['tip/reference'].publish(tip_reference_msg(far, sample))
    pubs['tip/reference'].publish(tip_reference_msg(step_stamp(nan_step, 1000.0), nan_sample))
    pubs['rod_forces/command'].publish(joint_state(far, efforts=[0.0] * 5))
    pubs['/clock'].publish(Clock(clock=joint_state(far).header.stamp))
    push = WrenchStamped()
    push.header.frame_id = 'tool_tip'
    push.wrench.force.x = 1e12
    pubs['disturbance/wrench'].publish(push)
    for pub in pubs.values():
        assert pub.wait_for_all_acked(Duration(seconds=30))


def flood_held(ex: Any, plant: int, seen: dict[str, int], pub: Any) -> float:
    """10,000 stale states on ``pub`` with the plant held; the flood's wall time [s].

    The plant is held (SIGSTOP) while the flood goes out (its readers are the controller,
    the sensors and the recorder), a few seconds: far below a DDS participant's lease.
    Held only once its last state is answered: a state still on its way (one the flood's
    traffic made the plant's writer resend) once never reached the controller, and the
    run failed at the liveness deadline.
    """
    flood = serialize_message(joint_state(0, FLOOD_POSITIONS, [0.0] * 5, [0.0] * 5))
    os.kill(plant, signal.SIGSTOP)
    try:
        hold_answered(ex, plant, seen)
        t0 = time.monotonic()
        for _ in range(10_000):
            pub.publish(flood)
        flood_s = time.monotonic() - t0
        assert pub.wait_for_all_acked(Duration(seconds=30))
    finally:  # the flood is in every reader ahead of the next state
        os.kill(plant, signal.SIGCONT)
    return flood_s


def genuine(topic: str, msg: Any) -> bool:
    """Whether a recorded message is the run's own, not one the injection test wrote."""
    stamp = stamp_ns(msg.clock if topic == '/clock' else msg.header.stamp)
    if stamp >= FAR_NS:
        return False
    if topic == '/joint_states':
        return list(msg.position) != FLOOD_POSITIONS
    if topic == '/tip/reference':
        return not math.isnan(msg.points[0].transforms[0].translation.y)
    return True


def test_injected_stamps_nan_and_a_flood_are_dropped_and_counted(
        clean: dict[str, Any], tmp_path: Path) -> None:
    """Far-future stamps on every input, a NaN reference, a 1e12 N push and a flood of
    10,000 stale states: counted drops, and otherwise the clean bag. The plant is held
    (SIGSTOP) while the flood goes out, so that every reader has it all before the run goes
    on, however slowly the injector publishes (it took 3.8 s, as long as the rest of the
    run, on a loaded machine, and the controller had counted 7261 when it stopped)."""
    domain = unique_domain()
    scenario = write_scenario(tmp_path)
    proc = start_bringup(tmp_path, 'injected', isolated_env(domain), scenario)
    with watching(domain) as (ctx, ex, watch):
        inj = Node('injector', context=ctx)
        ex.add_node(inj)
        pubs = {t: inj.create_publisher(m, t, q) for t, m, q in (
            ('joint_states', JointState, DATA_QOS),
            ('joint_reference', JointTrajectory, REFERENCE_QOS),
            ('tip/reference', MultiDOFJointTrajectory, REFERENCE_QOS),
            ('rod_forces/command', JointState, DATA_QOS),
            ('/clock', Clock, DATA_QOS),
            ('disturbance/wrench', WrenchStamped, 10))}
        # the plant's status showing 0.1 s: the niced readers have taken genuine stamps by
        # then (one that has accepted none would take a far-future stamp as its first)
        assert spin_until(ex, lambda: watch.sim_time_s >= 0.1, timeout_s=90.0)
        # each topic's counting readers matched: a volatile control-path reader never
        # gets a sample written before it matched
        assert spin_until(ex, lambda: all(
            set(names) <= {i.node_name for i in inj.get_subscriptions_info_by_topic(t)}
            and pubs[t].get_subscription_count() >= len(names)
            for t, names in COUNTING_READERS.items()), timeout_s=30.0)
        # the NaN reference ahead of the generator's newest (its lead, refilled by half)
        newest = [-1]
        inj.create_subscription(MultiDOFJointTrajectory, 'tip/reference', lambda m: (
            newest.__setitem__(0, max(newest[0], stamp_ns(m.header.stamp)))),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        seen = watch_steps(inj, FAR_NS)
        assert spin_until(ex, lambda: newest[0] >= 0, timeout_s=30.0)
        nan_step = step_of(newest[0], 1000.0) + 300
        assert nan_step < STEPS, f'the run was near its end (NaN step {nan_step})'
        inject(pubs, nan_step)
        flood_s = flood_held(ex, node_pids(str(scenario))['plant_simulator'], seen,
                             pubs['joint_states'])
        inj.destroy_node()
    result = finish(proc)
    print(f'flood: 10,000 joint_states in {flood_s:.2f} s')
    assert digests(result['bag'], genuine) == clean['digests']
    faults = result['faults']
    assert faults['controller']['dropped_bad_state_old_stamp'] == 10_000
    assert faults['controller']['dropped_bad_state_out_of_window'] == 1
    assert faults['controller']['dropped_bad_reference_out_of_window'] == 1
    assert faults['sensor_node']['dropped_bad_joint_states_old_stamp'] == 10_000
    assert faults['sensor_node']['dropped_bad_joint_states_out_of_window'] == 1
    assert faults['inverse_kinematics']['dropped_bad_reference_out_of_window'] == 1
    assert faults['inverse_kinematics']['dropped_bad_reference'] == 1  # the NaN
    assert faults['trajectory_generator']['dropped_clock_out_of_window'] == 1
    assert faults['bag_recorder']['dropped_clock_out_of_window'] == 1
    assert faults['plant_simulator']['dropped_future_command'] == 1
    assert faults['plant_simulator']['dropped_bad_wrench_too_large'] == 1
    assert faults['plant_simulator']['foreign_publishers'] >= 1


def test_two_concurrent_bringups_one_viewed_by_a_stuck_client_equal_the_solo_run(
        clean: dict[str, Any], tmp_path: Path) -> None:
    """Two bringups at once, neither given a domain: each picks its own, and each is the
    other's load (both graphs, the bridge and its clients on the two cores). The second
    runs the six nodes in one process (bringup --composed) with the Foxglove bridge beside
    them (--view, and --view-wait: the run starts once a client reads), a client reading
    and a second one that subscribes to every topic and never reads: both bags are bit for
    bit the six processes' solo run, every node reporting as in a clean run, and the
    reading client gets the states to the end.
    (That the bridge counts a stuck client's full send buffer is test_bridge's: a run this
    short may fit in the socket buffers.)"""
    from foxglove_client import FoxgloveClient, free_port, wait_for

    env = isolated_env(0)
    del env['ROS_DOMAIN_ID']
    port = free_port()
    procs = [start_bringup(tmp_path / name, name, env, None, *extra)
             for name, extra in (('first', ()),
                                 ('second', ('--composed', '--view', '--view-wait',
                                             '--view-port', str(port))))
             if (tmp_path / name).mkdir() is None]
    try:
        stuck = FoxgloveClient(port, stuck=True)
        reader = FoxgloveClient(port)
        assert wait_for(lambda: stuck.channel('/joint_states') is not None
                        and reader.channel('/joint_states') is not None, 90.0)
        reader.subscribe('/joint_states')  # first: the run waits for it
        stuck.subscribe(*stuck.topics())
        stuck.stop_reading()
        results = [finish(p) for p in procs]
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert results[0]['domain_id'] != results[1]['domain_id']
    for result in results:
        assert digests(result['bag']) == clean['digests']
        assert 'foreign_publishers' not in result['faults'].get('plant_simulator', {})
    composed = results[1]
    assert composed['faults'] == {} and composed['warnings'] == []
    assert {'controller', 'plant_simulator', 'sensor_node', 'bag_recorder',
            'inverse_kinematics', 'trajectory_generator'} <= set(composed['node_status'])
    stamps = [struct.unpack_from('<iI', raw, 4) for _, raw in reader.messages['/joint_states']]
    assert stamps and stamps[-1] == divmod((STEPS - 1) * 1_000_000, 1_000_000_000)
    bridge = last_status(composed['bag'], 'foxglove_bridge')
    assert int(bridge['clients_joined']) == 2 and int(bridge['forwarded']) > 0, bridge
    reader.close()
    stuck.close()
