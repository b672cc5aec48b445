"""The Foxglove bridge in a lockstep run (bringup --view), through a real WebSocket client.

One run serves every check here (--view-wait: it starts once the first client reads): two
clients connect, subscribe and decode what they get with the schemas the bridge
advertised; with the plant halted (SIGSTOP, so
that the run waits at a step however fast it goes) one client sets the controller's gain,
tries a gain the controller refuses, pushes the tool on disturbance/wrench and tries to
publish on joint_states. The truths are the bag and the core loop. (A client that stops
reading is in test_faults' concurrent bringups: against its clean run.)
"""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_client import FoxgloveClient, free_port, wait_for
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosutil import bag_messages, circle_scenario, isolated_env, node_pids, unique_domain

from engraver_ros.analysis import last_status
from engraver_ros.bag import typestore
from engraver_ros.contract import stamp_ns
from engraver_ros.core import load_controller_config, load_machine_params, load_scenario, simulate
from engraver_ros.paths import config_file

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]
DURATION_S = 0.8
STEPS = round(DURATION_S * 1000)
#: The plant is halted once a client has a state at or after this stamp [ns].
HALT_AT_NS = 100_000_000
#: The gain set through the bridge [1/s^2] (the file's is 2000) and the push [N].
NEW_KP = [1500.0, 1500.0, 1500.0]
PUSH_Y_N = 300.0


def wrench_cdr(force_y_n: float) -> bytes:
    """An unstamped geometry_msgs/WrenchStamped in frame tool_tip, as the app's publish
    panel sends it (CDR)."""
    store = typestore()
    types = store.types
    header = types['std_msgs/msg/Header'](types['builtin_interfaces/msg/Time'](0, 0),
                                          'tool_tip')
    vec = types['geometry_msgs/msg/Vector3']
    msg = types['geometry_msgs/msg/WrenchStamped'](
        header, types['geometry_msgs/msg/Wrench'](vec(0.0, force_y_n, 0.0), vec(0.0, 0.0, 0.0)))
    return bytes(store.serialize_cdr(msg, 'geometry_msgs/msg/WrenchStamped'))


def schema_store(channel: dict[str, Any]) -> Any:
    """A type store made from nothing but the channel's advertised ros2msg schema."""
    assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg'
    parts = channel['schema'].split('=' * 80 + '\n')
    types = dict(get_types_from_msg(parts[0], channel['schemaName']))
    for part in parts[1:]:
        first, _, body = part.partition('\n')
        name = first.removeprefix('MSG: ')
        pkg, _, kind = name.partition('/')
        types.update(get_types_from_msg(body, f'{pkg}/msg/{kind}'))
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


@pytest.fixture(scope='module')
def view_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The run and what the clients saw and were answered."""
    tmp = tmp_path_factory.mktemp('view')
    scenario = tmp / 'view_test.yaml'
    scenario.write_text(circle_scenario('view_test', DURATION_S))
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(scenario),
         '--params-file', 'computed_torque.yaml', '--output-dir', str(tmp), '--name', 'view',
         '--quiet', '--json', '--timeout-s', '150', '--view', '--view-wait', '--view-port',
         str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=isolated_env(unique_domain()), cwd=REPO)
    clients: list[FoxgloveClient] = []
    out: dict[str, Any] = {}
    try:
        first = FoxgloveClient(port)
        clients.append(first)
        assert wait_for(lambda: all(first.channel(t) for t in (
            '/joint_states', '/machine/markers', '/disturbance/applied')), 90.0), first.topics()
        first.subscribe('/joint_states', '/machine/markers')
        first.advertise(7, '/disturbance/wrench', 'geometry_msgs/msg/WrenchStamped')
        first.advertise(8, '/joint_states', 'sensor_msgs/msg/JointState')
        second = FoxgloveClient(port)
        clients.append(second)
        assert wait_for(lambda: second.channel('/joint_states') is not None)
        second.subscribe('/joint_states')
        assert wait_for(lambda: any(_stamp(raw) >= HALT_AT_NS for _, raw
                                    in list(first.messages['/joint_states'])), 90.0)
        plant = node_pids(str(scenario))['plant_simulator']
        os.kill(plant, signal.SIGSTOP)
        try:
            out['halted_at_ns'] = max(_stamp(raw) for _, raw in first.messages['/joint_states'])
            kp = '/controller.controller.computed_torque.kp'
            out['set'] = first.request_parameters('setParameters', 'set-kp', parameters=[
                {'name': kp, 'value': NEW_KP, 'type': 'float64_array'}])
            out['refused'] = first.request_parameters('setParameters', 'set-bad', parameters=[
                {'name': kp, 'value': [-1.0, 1500.0, 1500.0], 'type': 'float64_array'}])
            out['get'] = first.request_parameters('getParameters', 'get', parameterNames=[
                kp, '/controller.no_such_gain'])
            first.publish(7, wrench_cdr(PUSH_Y_N))
            first.publish(8, b'\x00\x01\x00\x00' + bytes(64))
            assert wait_for(lambda: len(first.error_statuses()) >= 4, 60.0), \
                first.error_statuses()
        finally:
            os.kill(plant, signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=200)
        assert proc.returncode == 0, stdout + stderr
    finally:
        for client in clients:
            client.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    out.update(bag=tmp / 'view', clients=clients, errors=first.error_statuses(),
               stderr=stderr)
    return out


def _stamp(raw: bytes) -> int:
    """The header stamp [ns] of a stamped message's CDR bytes (the header comes first)."""
    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


def bag_raw(bag: Path, topic: str) -> dict[int, bytes]:
    """Each message's raw bytes in the bag by its header stamp [ns]."""
    out = {}
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        assert connections, f'{topic} is not in the bag'  # rosbags would read every topic
        for connection, _, raw in reader.messages(connections=connections):
            out[msg_stamp(reader.deserialize(raw, connection.msgtype))] = bytes(raw)
    return out


def msg_stamp(msg: Any) -> int:
    """A message's stamp [ns]: its header's, or a MarkerArray's first marker's."""
    header = msg.header if hasattr(msg, 'header') else msg.markers[0].header
    return stamp_ns(header.stamp)


def test_clients_decode_with_the_advertised_schemas_what_the_bag_holds(
        view_run: dict[str, Any]) -> None:
    first, second = view_run['clients']
    bag = view_run['bag']
    for client, topics in ((first, ('/joint_states', '/machine/markers')),
                           (second, ('/joint_states',))):
        for topic in topics:
            channel = client.channel(topic)
            assert channel is not None
            store, msgtype = schema_store(channel), channel['schemaName']
            recorded = bag_raw(bag, topic)
            got = client.messages[topic]
            # every message from the client's first on, none lost, none doubled; the first
            # client's from the run's first (--view-wait waited for it), the second's from
            # when it subscribed
            stamps = [msg_stamp(store.deserialize_cdr(raw, msgtype)) for _, raw in got]
            assert stamps and stamps == [s for s in sorted(recorded) if s >= stamps[0]], \
                (topic, len(stamps))
            if client is first:
                assert stamps[0] == min(recorded) == 0, topic
            for _, raw in got:
                msg = store.deserialize_cdr(raw, msgtype)
                stamp = msg_stamp(msg)
                assert raw == recorded[stamp], (topic, stamp)  # forwarded as received
                truth = typestore().deserialize_cdr(recorded[stamp], msgtype)
                if topic == '/joint_states':
                    assert list(msg.name) == list(truth.name)
                    for field in ('position', 'velocity', 'effort'):
                        np.testing.assert_array_equal(getattr(msg, field), getattr(truth, field))
                else:
                    assert [(m.ns, m.id, m.type) for m in msg.markers] == \
                        [(m.ns, m.id, m.type) for m in truth.markers]
                    for a, b in zip(msg.markers, truth.markers, strict=True):
                        assert [(p.x, p.y, p.z) for p in a.points] == \
                            [(p.x, p.y, p.z) for p in b.points]
        # one per step from the subscription to the end: none lost, none doubled
        stamps = [_stamp(raw) for _, raw in client.messages['/joint_states']]
        assert stamps == list(range(stamps[0], STEPS * 1_000_000, 1_000_000))


def test_the_clients_clock_follows_sim_time(view_run: dict[str, Any]) -> None:
    for client in view_run['clients']:
        times = client.times
        assert times == sorted(times) and len(times) >= 100
        assert all(t % 1_000_000 == 0 for t in times)  # the /clock stamps, k ms
        assert times[-1] == STEPS * 1_000_000  # the last /clock: t_N
        # each message's log time is the sim time it was forwarded at: a /clock stamp
        log_times = [log_time for log_time, _ in client.messages['/joint_states']]
        assert log_times == sorted(log_times) and set(log_times) <= set(times)


def test_a_gain_set_through_the_bridge_applies_at_a_recorded_step(
        view_run: dict[str, Any]) -> None:
    bag = view_run['bag']
    answer = view_run['set']['parameters']
    assert answer == [{'name': '/controller.controller.computed_torque.kp',
                       'type': 'float64_array', 'value': NEW_KP}]
    # the controller's status names the step the new gains apply from
    since = sorted({int(v['law_since_step']) for v in _statuses(bag, 'controller')
                    if 'law_since_step' in v})
    assert len(since) == 2 and since[0] == 0, since  # the start, and the switch
    step = since[1]
    assert view_run['halted_at_ns'] // 1_000_000 < step < STEPS
    # before it the commands are the core loop's with the file's gains, bit for bit;
    # from it on they are not
    scenario = load_scenario(bag.parent / 'view_test.yaml')
    machine = load_machine_params(config_file('machine.yaml'))
    law = load_controller_config(config_file('computed_torque.yaml')).make_law(machine)
    core = simulate(machine, law, scenario.make_trajectory(
        start_m=(0.0, 0.0, -(machine.home_zp_m + machine.tool_length_m))), DURATION_S,
        disturbance=scenario.make_disturbance())
    commands = np.array([m.effort for m in bag_messages(bag, '/rod_forces/command')])
    assert commands.shape == (STEPS, 5)
    np.testing.assert_array_equal(commands[:step, 2:], core.rod_forces[:step])
    assert not np.array_equal(commands[step, 2:], core.rod_forces[step])
    events = [p for m in bag_messages(bag, '/parameter_events', by_stamp=False)
              for p in m.changed_parameters if p.name == 'controller.computed_torque.kp']
    assert [list(p.value.double_array_value) for p in events] == [NEW_KP]


def test_a_refused_set_returns_the_nodes_reason(view_run: dict[str, Any]) -> None:
    # the answer holds the value in force; the status the controller's own reason
    assert view_run['refused']['parameters'][0]['value'] == NEW_KP
    assert ('/controller.controller.computed_torque.kp: refused by /controller: '
            'controller.computed_torque.kp must be >= 0.0, got [-1.0, 1500.0, 1500.0]'
            in view_run['errors'])
    assert '/controller.no_such_gain: /controller declares no such parameter' \
        in view_run['errors']
    assert [p['name'] for p in view_run['get']['parameters']] == \
        ['/controller.controller.computed_torque.kp']


def test_a_client_push_reaches_the_plant_and_a_topic_not_allowed_is_refused(
        view_run: dict[str, Any]) -> None:
    bag = view_run['bag']
    # the plant's copy of every push it received: the client's bytes, as the bridge sent
    # them; the recorder's own reader of disturbance/wrench may have matched the bridge's
    # writer too late for it (niced, on a loaded machine), but not other bytes
    received = bag_raw_list(bag, '/disturbance/received')
    assert received == [wrench_cdr(PUSH_Y_N)]
    assert set(bag_raw_list(bag, '/disturbance/wrench', present=False)) <= set(received)
    applied = np.array([m.wrench.force.y for m in bag_messages(bag, '/disturbance/applied')])
    pushed = np.flatnonzero(applied == PUSH_Y_N)
    assert len(pushed) == 200  # external_wrench_hold_s: 0.2 s at 1 kHz, in a row
    assert np.all(np.diff(pushed) == 1)
    assert pushed[0] > view_run['halted_at_ns'] // 1_000_000
    assert int(last_status(bag, 'plant_simulator')['external_wrenches']) == 1
    # joint_states is not on the allow-list: refused at the advertisement and its message
    assert any(e.startswith('client publishing on /joint_states refused: not on the '
                            "bridge's allow-list (client_topics: /disturbance/wrench)")
               for e in view_run['errors']), view_run['errors']
    assert any('that channel was not accepted' in e for e in view_run['errors'])
    bridge = last_status(bag, 'foxglove_bridge')
    assert int(bridge['dropped_client_advertise']) == 1
    assert int(bridge['dropped_client_publish']) == 1
    assert int(bridge['client_messages_published']) == 1
    assert len(bag_raw(bag, '/joint_states')) == STEPS  # nothing injected


def _statuses(bag: Path, node: str) -> list[dict[str, str]]:
    return [{kv.key: kv.value for kv in s.values} for m in bag_messages(bag, '/diagnostics', False)
            for s in m.status if s.hardware_id == node]


def bag_raw_list(bag: Path, topic: str, present: bool = True) -> list[bytes]:
    """The raw bytes of every message of ``topic`` in bag order (``present``: the bag must
    have the topic)."""
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        assert connections or not present, f'{topic} is not in the bag'
        # rosbags reads every topic for an empty list of connections
        return [bytes(raw) for _, _, raw in reader.messages(connections=connections)] \
            if connections else []
