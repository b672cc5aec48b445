"""Crash-safe bags: a killed writer or recorder, `engraver bag repair`, truncated files."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import rosutil
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from engraver_ros.bag import (
    BagError,
    BagWriter,
    RepairError,
    read_messages,
    read_summary,
    repair_bag,
    typestore,
)
from engraver_ros.contract import stamp_ns
from engraver_ros.nodes.messages import joint_state
from engraver_ros.nodes.qos import DATA_QOS
from engraver_ros.nodes.stamps import to_time

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
NS_PER_MS = 1_000_000
#: the recorder's flush period (flush_period_s) and the bound a kill may cost [ns]
FLUSH_NS = 100 * NS_PER_MS
LOSS_BOUND_NS = 200 * NS_PER_MS
CLOCK = 'rosgraph_msgs/msg/Clock'
JOINT_STATE = 'sensor_msgs/msg/JointState'


def clock_bytes(stamp_ns: int) -> bytes:
    """CDR bytes of a rosgraph_msgs/Clock of ``stamp_ns`` (unique per stamp)."""
    store = typestore()
    time_type = store.types['builtin_interfaces/msg/Time']
    msg = store.types[CLOCK](clock=time_type(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9))
    return bytes(store.serialize_cdr(msg, CLOCK))


def state_bytes(k: int) -> bytes:
    """CDR bytes of a JointState stamped at step k (1 kHz), efforts k."""
    store = typestore()
    cls = store.types[JOINT_STATE]
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=k // 1000,
                                                         nanosec=(k % 1000) * NS_PER_MS),
        frame_id='')
    msg = cls(header=header, name=['rod_1', 'rod_2', 'rod_3'],
              position=np.array([0.4 + 1e-6 * k, 0.41, 0.42]), velocity=np.zeros(3),
              effort=np.full(3, float(k)))
    return bytes(store.serialize_cdr(msg, JOINT_STATE))


def write_small_bag(path: Path, steps: int, storage: str = 'mcap') -> list[tuple[str, int, bytes]]:
    """A closed bag of ``steps`` 1 kHz steps, /clock and /joint_states; what was written."""
    writer = BagWriter(path, storage, {'law': 'pd', 'seed': '3'}, flush_period_ns=FLUSH_NS)
    written = []
    for k in range(steps):
        for topic, msgtype, raw in (('/clock', CLOCK, clock_bytes(k * NS_PER_MS)),
                                    ('/joint_states', JOINT_STATE, state_bytes(k))):
            writer.write(topic, msgtype, k * NS_PER_MS, raw)
            written.append((topic, k * NS_PER_MS, raw))
    writer.close()
    return written


def bag_records(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, timestamp, bytes) of every message of a complete bag, in file order."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def test_repair_of_a_truncated_mcap_keeps_every_complete_message(tmp_path: Path) -> None:
    """Cut anywhere, the file gives back exactly the messages it holds whole, same bytes."""
    complete = tmp_path / 'complete'
    written = write_small_bag(complete, 400)
    source = (complete / 'complete.mcap').read_bytes()
    provisional = tmp_path / 'provisional.yaml'
    # the metadata a killed recorder leaves: written at open, with the marker
    probe = BagWriter(tmp_path / 'probe', 'mcap', {'law': 'pd', 'seed': '3'})
    shutil.copyfile(tmp_path / 'probe' / 'metadata.yaml', provisional)
    probe.close()
    # where each message's record ends in the file (payloads are unique)
    ends = []
    for _, _, raw in written:
        at = source.find(raw)
        assert at > 0
        ends.append(at + len(raw))
    offsets = sorted({*range(0, len(source), max(1, len(source) // 37)), len(source) - 1,
                      len(source) - 37, ends[len(ends) // 2], ends[len(ends) // 2] - 1})
    for offset in offsets:
        cut = tmp_path / f'cut_{offset}'
        cut.mkdir()
        (cut / f'cut_{offset}.mcap').write_bytes(source[:offset])
        shutil.copyfile(provisional, cut / 'metadata.yaml')
        if offset < 8:  # not even the magic: not an mcap file
            with pytest.raises(RepairError, match=str(cut)):
                repair_bag(cut, out=tmp_path / f'fixed_{offset}')
            continue
        result = repair_bag(cut, out=tmp_path / f'fixed_{offset}')
        expected = [w for w, end in zip(written, ends, strict=True) if end <= offset]
        assert result.message_count == len(expected), offset
        assert result.custom_data == {'law': 'pd', 'seed': '3'}
        assert (cut / f'cut_{offset}.mcap').read_bytes() == source[:offset]  # untouched
        if expected:
            assert bag_records(result.bag_path) == expected, offset
            assert read_summary(result.bag_path).custom_data == {'law': 'pd', 'seed': '3'}
    # the whole file: everything, and the custom_data of its own metadata record too
    whole = tmp_path / 'whole'
    whole.mkdir()
    (whole / 'whole.mcap').write_bytes(source)
    result = repair_bag(whole, out=tmp_path / 'fixed_whole')
    assert bag_records(result.bag_path) == written
    assert result.custom_data == {'law': 'pd', 'seed': '3'} and result.dropped_bytes == 0


WRITER_SCRIPT = textwrap.dedent('''
    import os, signal, sys
    sys.path[:0] = sys.argv[3].split(os.pathsep)  # this file's folder and the suite's helpers
    from test_bag_crash import CLOCK, FLUSH_NS, NS_PER_MS, clock_bytes
    from engraver_ros.bag import BagWriter
    writer = BagWriter(sys.argv[1], sys.argv[2], {'law': 'pd'}, flush_period_ns=FLUSH_NS)
    for k in range(int(sys.argv[4])):
        writer.write('/clock', CLOCK, k * NS_PER_MS, clock_bytes(k * NS_PER_MS))
    os.kill(os.getpid(), signal.SIGKILL)
''')


@pytest.mark.graph
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_killed_writer_loses_less_than_its_flush_period(tmp_path: Path, storage: str) -> None:
    """BagWriter killed mid-stream: repaired in place, < flush_period of stamps lost."""
    bag = tmp_path / 'killed'
    steps = 1234
    paths = os.pathsep.join([str(HERE), str(HERE.parent)])
    proc = subprocess.run([sys.executable, '-c', WRITER_SCRIPT, str(bag), storage, paths,
                           str(steps)], cwd=REPO, timeout=60, capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    with pytest.raises(BagError, match='engraver bag repair'):
        read_summary(bag)
    out = subprocess.run([sys.executable, '-m', 'engraver_ros.cli', 'bag', 'repair', str(bag)],
                         cwd=REPO, timeout=60, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f'repaired {bag} ({storage}): ') and '/clock' in out.stdout
    summary = read_summary(bag)
    last_ns = (steps - 1) * NS_PER_MS
    assert summary.custom_data == {'law': 'pd'}
    assert last_ns - summary.end_ns < FLUSH_NS
    stamps = [stamp_ns(m.clock) for _, m in read_messages(bag, '/clock')]
    assert stamps == [k * NS_PER_MS for k in range(len(stamps))]  # a prefix, in order
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    assert (bag / f'killed{suffix}.orig').is_file() and (bag / 'metadata.yaml.orig').is_file()
    again = subprocess.run([sys.executable, '-m', 'engraver_ros.cli', 'bag', 'repair',
                            str(bag)], cwd=REPO, timeout=60, capture_output=True, text=True)
    assert again.returncode == 2 and 'exists already' in again.stderr, again.stderr


def test_repair_refuses_what_is_not_a_bag(tmp_path: Path) -> None:
    """Exit code 2 and one line naming the path."""
    (tmp_path / 'file.txt').write_text('x')
    (tmp_path / 'empty').mkdir()
    fake = tmp_path / 'fake'
    fake.mkdir()
    (fake / 'fake.mcap').write_bytes(b'not an mcap file at all')
    for path in (tmp_path / 'missing', tmp_path / 'file.txt', tmp_path / 'empty', fake):
        out = subprocess.run([sys.executable, '-m', 'engraver_ros.cli', 'bag', 'repair',
                              str(path)], cwd=REPO, timeout=60, capture_output=True, text=True)
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0], out.stderr
    assert (fake / 'fake.mcap').read_bytes() == b'not an mcap file at all'
    write_small_bag(tmp_path / 'done', 10)
    with pytest.raises(RepairError, match=f'{tmp_path / "done"} exists already'):
        repair_bag(tmp_path / 'done', out=tmp_path / 'done')


def recorder_process(tmp_path: Path, domain: int, storage: str, topics: list[str],
                     log: Path) -> subprocess.Popen[bytes]:
    """The bag_recorder executable, stamping in sim time, writing ``tmp_path/bag``."""
    return subprocess.Popen(
        [sys.executable, '-m', 'engraver_ros.nodes.bag_recorder', '--ros-args',
         '-p', f'output_dir:={tmp_path}', '-p', 'bag_name:=bag', '-p', f'storage:={storage}',
         '-p', f'topics:=[{", ".join(topics)}]', '-p', 'use_sim_time:=true'],
        cwd=REPO, env=rosutil.isolated_env(domain), stdout=log.open('wb'),
        stderr=subprocess.STDOUT)


@pytest.mark.graph
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_of_the_recorder_loses_at_most_the_last_0_2_s(tmp_path: Path,
                                                             storage: str) -> None:
    """A recorder fed at 1 kHz in sim time, SIGKILLed: after repair every message stamped
    more than 0.2 s before the kill is in the bag, with its bytes."""
    domain = rosutil.unique_domain()
    topics = ['/clock', 'joint_states', 'rod_forces/command']
    proc = recorder_process(tmp_path, domain, storage, topics, tmp_path / 'recorder.log')
    kill_step = 1500
    try:
        with rosutil.ros_context(domain) as (context, executor):
            node = Node('source', context=context)
            executor.add_node(node)
            clock = node.create_publisher(Clock, '/clock', DATA_QOS)
            states = node.create_publisher(JointState, 'joint_states', DATA_QOS)
            commands = node.create_publisher(JointState, 'rod_forces/command',
                                             DATA_QOS)
            assert rosutil.spin_until(executor, lambda: clock.get_subscription_count() >= 1
                                      and states.get_subscription_count() >= 1
                                      and commands.get_subscription_count() >= 1,
                                      timeout_s=20.0), 'the recorder did not subscribe'
            time.sleep(0.5)  # every endpoint matched both ways
            state, command = joint_state(0), joint_state(0)
            start = time.monotonic()
            for k in range(kill_step + 1):
                stamp = k * NS_PER_MS
                clock.publish(Clock(clock=to_time(stamp)))
                joint_state(stamp, [0.4 + 1e-6 * k, 0.41, 0.42], [0.0] * 3,
                            [float(k)] * 3, msg=state)
                states.publish(state)
                joint_state(stamp, (), (), [-float(k)] * 3, msg=command)
                commands.publish(command)
                # 1 kHz of wall time: sim time runs as in a 1x lockstep run
                time.sleep(max(0.0, start + (k + 1) * 1e-3 - time.monotonic()))
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
            node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    bag = tmp_path / 'bag'
    result = repair_bag(bag)
    kill_ns = kill_step * NS_PER_MS
    for topic in ('/clock', '/joint_states', '/rod_forces/command'):
        if topic == '/clock':
            stamps = [stamp_ns(m.clock) for _, m in read_messages(bag, topic)]
        else:
            stamps = [stamp_ns(m.header.stamp) for _, m in read_messages(bag, topic)]
        assert stamps == [k * NS_PER_MS for k in range(len(stamps))], topic  # no gap
        lost_ns = kill_ns - stamps[-1]
        print(f'{storage} {topic}: {len(stamps)} of {kill_step + 1} kept, the last '
              f'{lost_ns / 1e6:.0f} ms before the kill lost')
        assert lost_ns <= LOSS_BOUND_NS, (topic, lost_ns)
    assert result.counts['/joint_states'] >= (kill_ns - LOSS_BOUND_NS) // NS_PER_MS
    messages = read_messages(bag, 'joint_states')
    assert [float(m.effort[0]) for _, m in messages] == [float(k) for k in range(len(messages))]


@pytest.mark.graph
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_stop_signal_drains_the_backlog(tmp_path: Path, signum: int) -> None:
    """Signalled while behind a burst, the recorder writes every message, then
    finalizes the bag (a second SIGINT meanwhile changes nothing); exit 0, no traceback."""
    domain = rosutil.unique_domain()
    log = tmp_path / 'recorder.log'
    proc = recorder_process(tmp_path, domain, 'mcap', ['joint_states', 'rod_forces/command'],
                            log)
    burst = 4000
    try:
        with rosutil.ros_context(domain) as (context, executor):
            node = Node('source', context=context)
            executor.add_node(node)
            states = node.create_publisher(JointState, 'joint_states', DATA_QOS)
            commands = node.create_publisher(JointState, 'rod_forces/command',
                                             DATA_QOS)
            assert rosutil.spin_until(executor, lambda: states.get_subscription_count() >= 1
                                      and commands.get_subscription_count() >= 1,
                                      timeout_s=20.0), 'the recorder did not subscribe'
            time.sleep(0.5)
            # the recorder is stopped while the burst goes out, so that the signal finds it
            # behind, whatever the machine's speed (with the burst read before the signal,
            # nothing would be left to drain)
            proc.send_signal(signal.SIGSTOP)
            msg = joint_state(0)
            for k in range(burst):
                joint_state(k * NS_PER_MS, [0.1] * 3, [0.0] * 3, [float(k)] * 3, msg=msg)
                states.publish(msg)
                commands.publish(msg)
            proc.send_signal(signum)
            proc.send_signal(signal.SIGCONT)
            if signum == signal.SIGINT:
                time.sleep(0.3)
                proc.send_signal(signal.SIGINT)  # a second Ctrl-C while it finalizes
            assert proc.wait(timeout=30) == 0, log.read_text()
            node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = log.read_text()
    assert 'Traceback' not in output, output
    after = int(output.split('; ')[-1].split()[0])
    print(f'{signal.Signals(signum).name}: {after} of {2 * burst} messages came in after the '
          f'stop signal')
    assert after > 0, output  # there was a backlog, and it is in the bag
    summary = read_summary(tmp_path / 'bag')  # complete without a repair
    assert summary.counts == {'/joint_states': burst, '/rod_forces/command': burst}, output
    efforts = [float(m.effort[0]) for _, m in read_messages(tmp_path / 'bag', 'joint_states')]
    assert efforts == [float(k) for k in range(burst)]
