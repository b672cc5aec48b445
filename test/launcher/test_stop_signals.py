"""SIGINT and SIGTERM: every node stops cleanly (exit 0, no traceback), the bag is complete.

(test_signals.py is about trajectories and disturbances, the control signals.)
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rosutil
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosutil import alive, children

from engraver_ros.analysis import last_status
from engraver_ros.bag import read_messages, read_summary
from engraver_ros.contract import stamp_ns, step_of
from engraver_ros.launcher import NODES
from engraver_ros.paths import config_file

REPO = Path(__file__).resolve().parents[2]
#: a run longer than the tests wait: they stop it mid-run
SCENARIO = rosutil.circle_scenario('stop_test', 30.0)
#: plant steps to wait for before the signal
STEPS_BEFORE_STOP = 300


def wait_for_steps(domain: int, procs: list[subprocess.Popen[bytes]], steps: int,
                   timeout_s: float = 40.0) -> int:
    """Follow the plant's status on ``domain`` until it reports ``steps``; return them."""
    seen = {'steps': -1}

    def on_status(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == 'plant_simulator':
                for kv in status.values:
                    if kv.key == 'steps':
                        seen['steps'] = int(kv.value)

    with rosutil.ros_context(domain) as (context, executor):
        node = Node('stop_test_watch', context=context)
        executor.add_node(node)
        node.create_subscription(DiagnosticArray, '/diagnostics', on_status, 100)
        ok = rosutil.spin_until(executor, lambda: seen['steps'] >= steps
                                or any(p.poll() is not None for p in procs), timeout_s)
        node.destroy_node()
    assert ok and seen['steps'] >= steps, f'the plant did not step ({seen})'
    return seen['steps']


def command_of(pid: int) -> str:
    """The command line of process ``pid`` ('' once it is gone)."""
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def check_lockstep_bag(bag: Path) -> tuple[int, int]:
    """A complete bag: every state from step 0 with no gap, the command of each state the
    plant went on from, and as many as the plant's last status counts."""
    assert (bag / 'metadata.yaml').is_file()
    summary = read_summary(bag)  # complete: no repair needed
    states = [step_of(stamp_ns(m.header.stamp), 1000.0)
              for _, m in read_messages(bag, 'joint_states')]
    commands = [step_of(stamp_ns(m.header.stamp), 1000.0)
                for _, m in read_messages(bag, 'rod_forces/command')]
    assert states == list(range(len(states))) and len(states) > STEPS_BEFORE_STOP
    assert commands == list(range(len(commands)))
    steps = int(last_status(bag, 'plant_simulator')['steps'])
    # state k+1 is published once command k is applied: steps applied = states - 1
    assert len(states) == steps + 1, (len(states), steps)
    assert steps <= len(commands) <= len(states), (len(commands), steps)
    assert summary.counts['/joint_states'] == len(states)
    return len(states), len(commands)


def bringup_process(tmp_path: Path, domain: int, mode: str) -> subprocess.Popen[str]:
    scenario = tmp_path / 'stop_test.yaml'
    scenario.write_text(SCENARIO)
    return subprocess.Popen(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(scenario),
         '--output-dir', str(tmp_path), '--name', 'bag', '--quiet', '--mode', mode],
        cwd=REPO, env=rosutil.isolated_env(domain), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, start_new_session=True)  # its own group


@pytest.mark.graph
@pytest.mark.parametrize(('how', 'mode'), [('ctrl-c', 'lockstep'), pytest.param(
    'sigterm', 'realtime', marks=pytest.mark.realtime)])
def test_bringup_stops_the_graph_in_order(tmp_path: Path, how: str, mode: str) -> None:
    """Ctrl-C in bringup's terminal (SIGINT to its process group) or SIGTERM to bringup:
    every node stops, the bag is complete, no orphan, no traceback; exit 130 / 143."""
    domain = rosutil.unique_domain()
    proc = bringup_process(tmp_path, domain, mode)
    try:
        wait_for_steps(domain, [proc], STEPS_BEFORE_STOP)
        nodes = children(proc.pid)
        assert len(nodes) == len(NODES), nodes
        start = time.monotonic()
        if how == 'ctrl-c':
            os.killpg(proc.pid, signal.SIGINT)  # the terminal's Ctrl-C: the whole group
        else:
            proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=60)
        stop_s = time.monotonic() - start
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    signum = signal.SIGINT if how == 'ctrl-c' else signal.SIGTERM
    assert proc.returncode == 128 + signum, output
    assert f'interrupted by {signal.Signals(signum).name}' in output, output
    assert f'bag {tmp_path / "bag"} is complete' in output, output
    assert 'Traceback' not in output, output
    assert [pid for pid in nodes if alive(pid)] == [], 'orphan node processes'
    logs = tmp_path / '.logs' / 'bag'
    for name in NODES:
        text = (logs / f'{name}.log').read_text()
        assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, (name, text)
    if mode == 'lockstep':
        states, commands = check_lockstep_bag(tmp_path / 'bag')
    else:
        states = read_summary(tmp_path / 'bag').counts['/joint_states']
        commands = read_summary(tmp_path / 'bag').counts.get('/rod_forces/command', 0)
    print(f'{how} {mode}: stopped in {stop_s:.2f} s, {states} states, {commands} commands')


@pytest.mark.graph
def test_a_killed_bringup_takes_its_nodes_with_it(tmp_path: Path) -> None:
    """bringup SIGKILLed mid-run (it can run no handler): the kernel stops each node
    (SIGINT: parent death), none is left running, and the recorder closes a complete bag."""
    domain = rosutil.unique_domain()
    proc = bringup_process(tmp_path, domain, 'lockstep')
    try:
        wait_for_steps(domain, [proc], STEPS_BEFORE_STOP)
        nodes = children(proc.pid)
        assert len(nodes) == len(NODES), nodes
        proc.kill()
        proc.communicate(timeout=30)
        deadline = time.monotonic() + 60.0
        while [pid for pid in nodes if alive(pid)] and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [command_of(pid) for pid in nodes if alive(pid)]
    finally:
        for pid in children(proc.pid) + nodes:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    logs = tmp_path / '.logs' / 'bag'
    assert left == [], ('orphan node processes', {
        name: (logs / f'{name}.log').read_text()[-2000:] for name in NODES})
    for name in NODES:
        text = (logs / f'{name}.log').read_text()
        assert 'Traceback' not in text, (name, text)
    assert 'closed,' in (logs / 'bag_recorder.log').read_text()
    check_lockstep_bag(tmp_path / 'bag')


@pytest.mark.graph
@pytest.mark.parametrize(('signum', 'mode'), [(signal.SIGINT, 'lockstep'), pytest.param(
    signal.SIGTERM, 'realtime', marks=pytest.mark.realtime)])
def test_every_node_exits_0_on_a_signal_to_all(tmp_path: Path, signum: int, mode: str) -> None:
    """The six-terminal graph, every node signalled at once (Ctrl-C in each terminal, or
    a SIGTERM from a supervisor): each exits 0 without a traceback; the bag is complete."""
    from engraver_ros.launcher import node_commands

    domain = rosutil.unique_domain()
    run = tmp_path / 'run.yaml'
    run.write_text(rosutil.run_file_text(tmp_path, 'bag', 'stop_test'))
    scenario = tmp_path / 'stop_test.yaml'
    scenario.write_text(SCENARIO)
    files = [config_file('machine.yaml'), config_file('computed_torque.yaml'), scenario]
    commands = node_commands(files, run, None, 1000.0, mode, None)
    env = rosutil.isolated_env(domain)
    procs: dict[str, subprocess.Popen[bytes]] = {}
    try:
        for name in NODES:
            procs[name] = subprocess.Popen(
                commands[name], cwd=REPO, env=env, stdout=(tmp_path / f'{name}.log').open('wb'),
                stderr=subprocess.STDOUT)
        wait_for_steps(domain, list(procs.values()), STEPS_BEFORE_STOP)
        for proc in procs.values():
            proc.send_signal(signum)
        codes = {name: proc.wait(timeout=30) for name, proc in procs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    logs = {name: (tmp_path / f'{name}.log').read_text() for name in NODES}
    assert codes == dict.fromkeys(NODES, 0), {n: logs[n][-2000:] for n, c in codes.items() if c}
    for name, text in logs.items():
        assert 'Traceback' not in text and 'context is invalid' not in text, (name, text)
    assert 'closed,' in logs['bag_recorder'], logs['bag_recorder']
    summary = read_summary(tmp_path / 'bag')
    assert summary.counts['/joint_states'] > STEPS_BEFORE_STOP
    if mode == 'lockstep':
        check_lockstep_bag(tmp_path / 'bag')


def test_a_dead_node_is_named_with_its_signal() -> None:
    """bringup's report of a node that died: the signal's name, not a negative code."""
    from engraver_ros.launcher.processes import death

    assert death('bag_recorder', -signal.SIGKILL) == 'bag_recorder was killed by SIGKILL'
    assert death('controller', -signal.SIGSEGV) == 'controller was killed by SIGSEGV'
    assert death('plant_simulator', 2) == 'plant_simulator exited with code 2'
