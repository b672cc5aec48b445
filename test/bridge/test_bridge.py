"""The bridge's core without ROS: schemas, parameter translation, the allow-list, and the
server itself through a real WebSocket client (a stand-in for the node's side)."""

from __future__ import annotations

import time
from concurrent.futures import Future
from types import SimpleNamespace
from typing import Any

import foxglove
import pytest
from foxglove import ParameterType
from foxglove_client import FoxgloveClient, wait_for

from engraver_ros.bag import typestore
from engraver_ros.bridge import (
    BridgeServer,
    ClientTopics,
    ParameterAnswer,
    UnknownTypeError,
    clock_stamp_ns,
    host_warning,
    ros2msg_schema,
)
from engraver_ros.bridge import parameters as fxp
from engraver_ros.nodes.topics import TOPIC_TYPES

RESOLVED = {t: t if t.startswith('/') else f'/{t}' for t in TOPIC_TYPES}
WRENCH = 'geometry_msgs/msg/WrenchStamped'


def test_schema_is_the_msg_text_with_its_dependencies() -> None:
    text = ros2msg_schema(WRENCH).decode()
    assert text.startswith('std_msgs/Header header\ngeometry_msgs/Wrench wrench\n')
    assert f'{"=" * 80}\nMSG: geometry_msgs/Vector3\nfloat64 x\n' in text
    with pytest.raises(UnknownTypeError, match='no definition of message type my_pkg/msg/X'):
        ros2msg_schema('my_pkg/msg/X')


def test_clock_stamp_of_cdr_bytes() -> None:
    store = typestore()
    clock = store.types['rosgraph_msgs/msg/Clock'](store.types['builtin_interfaces/msg/Time'](
        3, 250_000_000))
    assert clock_stamp_ns(bytes(store.serialize_cdr(clock, 'rosgraph_msgs/msg/Clock'))) == \
        3_250_000_000
    with pytest.raises(ValueError, match='/clock: 5 bytes, a Clock has 12'):
        clock_stamp_ns(b'12345')


def test_parameter_names_split_at_the_first_dot() -> None:
    assert fxp.split_name('/controller.controller.computed_torque.kp') == \
        ('/controller', 'controller.computed_torque.kp')
    assert fxp.split_name('/ns/plant.substeps') == ('/ns/plant', 'substeps')
    for bad in ('controller.kp', '/controller', '/.kp', '/controller.'):
        with pytest.raises(ValueError, match='expected /<node>.<parameter>'):
            fxp.split_name(bad)


def value(kind: int, **field: Any) -> SimpleNamespace:
    """A ParameterValue of ``kind`` with ``field`` (the others empty)."""
    return SimpleNamespace(type=kind, **field)


def test_ros_values_go_to_foxglove_typed() -> None:
    cases = [
        (value(fxp.DOUBLE, double_value=2.0), 2.0, ParameterType.Float64),
        (value(fxp.DOUBLE_ARRAY, double_array_value=[1.0, 2.0]), [1.0, 2.0],
         ParameterType.Float64Array),
        (value(fxp.INTEGER, integer_value=7), 7, None),
        (value(fxp.BOOL, bool_value=True), True, None),
        (value(fxp.STRING, string_value='pd'), 'pd', None),
        (value(fxp.INTEGER_ARRAY, integer_array_value=[1, 2]), [1, 2], None),
        (value(fxp.STRING_ARRAY, string_array_value=['a']), ['a'], None),
        (value(fxp.BOOL_ARRAY, bool_array_value=[True, False]), [True, False], None),
        (value(fxp.BYTE_ARRAY, byte_array_value=[b'\x01', b'\x02']), b'\x01\x02',
         ParameterType.ByteArray),
    ]
    for ros, native, hint in cases:
        param = fxp.to_foxglove('/n.p', ros)
        assert (param.name, param.get_value(), param.type) == ('/n.p', native, hint)
    assert fxp.to_foxglove('/n.p', value(fxp.NOT_SET)).get_value() is None


def test_app_values_take_the_parameters_ros_type() -> None:
    p = foxglove.Parameter
    # JSON has no 1.0: a whole number for a double is that double
    assert fxp.ros_value(p('/n.a', value=2), fxp.DOUBLE) == (fxp.DOUBLE, 2.0)
    assert fxp.ros_value(p('/n.a', value=2), fxp.INTEGER) == (fxp.INTEGER, 2)
    assert fxp.ros_value(p('/n.a', value=[1500, 1500, 1500]), fxp.DOUBLE_ARRAY) == \
        (fxp.DOUBLE_ARRAY, [1500.0, 1500.0, 1500.0])
    assert fxp.ros_value(p('/n.a', value=[1, 2], type=ParameterType.Float64Array),
                         fxp.NOT_SET) == (fxp.DOUBLE_ARRAY, [1.0, 2.0])
    assert fxp.ros_value(p('/n.a', value=[1, 2]), fxp.INTEGER_ARRAY) == \
        (fxp.INTEGER_ARRAY, [1, 2])
    assert fxp.ros_value(p('/n.a', value='pd'), fxp.STRING) == (fxp.STRING, 'pd')
    assert fxp.ros_value(p('/n.a', value=True), fxp.BOOL) == (fxp.BOOL, True)
    # a type the node does not take stays what it is: the node refuses it, with its reason
    assert fxp.ros_value(p('/n.a', value='fast'), fxp.DOUBLE) == (fxp.STRING, 'fast')
    with pytest.raises(ValueError, match='/n.a: no value given'):
        fxp.ros_value(p('/n.a'), fxp.DOUBLE)
    with pytest.raises(ValueError, match='/n.a: a list of int, str has no ROS 2 parameter'):
        fxp.ros_value(p('/n.a', value=[1, 'x']), fxp.DOUBLE_ARRAY)
    with pytest.raises(ValueError, match='/n.a: a dict value has no ROS 2 parameter type'):
        fxp.ros_value(p('/n.a', value={'k': 1}), fxp.DOUBLE)


def test_allow_list_and_host() -> None:
    allowed = ClientTopics.of(['disturbance/wrench'], RESOLVED, TOPIC_TYPES)
    assert allowed.types == {'/disturbance/wrench': WRENCH}
    assert allowed.refusal('/disturbance/wrench', 'cdr', WRENCH) is None
    assert allowed.refusal('/tip/state', 'cdr', 'geometry_msgs/msg/PoseStamped') == (
        "client publishing on /tip/state refused: not on the bridge's allow-list "
        '(client_topics: /disturbance/wrench)')
    assert 'encoding \'json\', the bridge takes cdr only' in allowed.refusal(
        '/disturbance/wrench', 'json', WRENCH)
    assert "schema 'std_msgs/msg/String', the topic is geometry_msgs/msg/WrenchStamped" in \
        allowed.refusal('/disturbance/wrench', 'cdr', 'std_msgs/msg/String')
    with pytest.raises(ValueError, match='client topics: no/such not a topic of the graph'):
        ClientTopics.of(['no/such'], RESOLVED, TOPIC_TYPES)
    with pytest.raises(ValueError, match='client topics: joint_states written by the graph'):
        ClientTopics.of(['joint_states'], RESOLVED, TOPIC_TYPES)
    assert host_warning('127.0.0.1') is None
    assert 'listens on 0.0.0.0, not 127.0.0.1' in host_warning('0.0.0.0')


class FakeGraph:
    """The node's side: records what the server asks, answers parameters at once."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, Any]] = []
        self.answer = True

    def subscribe(self, topic: str) -> None:
        self.calls.append(('subscribe', topic))

    def unsubscribe(self, topic: str) -> None:
        self.calls.append(('unsubscribe', topic))

    def fetch_parameters(self, names: list[str], done: Future[ParameterAnswer]) -> None:
        self.calls.append(('get', names))
        if self.answer:
            done.set_result(([foxglove.Parameter('/n.kp', value=2.5)], ['/n.x: no such']))

    def apply_parameters(self, params: list[Any], done: Future[ParameterAnswer]) -> None:
        self.calls.append(('set', [(p.name, p.get_value()) for p in params]))
        done.set_result((params, []))

    def advertise_client(self, topic: str, msgtype: str) -> None:
        self.calls.append(('advertise', (topic, msgtype)))

    def publish(self, topic: str, raw: bytes) -> None:
        self.calls.append(('publish', (topic, raw)))


@pytest.fixture
def served() -> Any:
    """A server on a free port, its fake graph served from a thread, and a client."""
    import threading

    server = BridgeServer(host='127.0.0.1', port=0, backlog=8, request_timeout_s=1.0,
                          client_topics=ClientTopics.of(['disturbance/wrench'], RESOLVED,
                                                        TOPIC_TYPES))
    graph = FakeGraph()
    running = threading.Event()
    running.set()

    def serve() -> None:
        while running.is_set():
            server.serve(graph)
            time.sleep(0.005)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    client = FoxgloveClient(server.port)
    # the reader thread takes serverInfo, the server's first message, as it comes
    assert wait_for(lambda: bool(client.server_info), 30.0), 'no serverInfo'
    yield server, graph, client
    running.clear()
    thread.join()
    client.close()
    server.stop()


def wrench_bytes() -> bytes:
    store = typestore()
    t = store.types
    msg = t[WRENCH](t['std_msgs/msg/Header'](t['builtin_interfaces/msg/Time'](0, 0), 'tool_tip'),
                    t['geometry_msgs/msg/Wrench'](t['geometry_msgs/msg/Vector3'](1.0, 2.0, 3.0),
                                                  t['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0)))
    return bytes(store.serialize_cdr(msg, WRENCH))


def test_server_forwards_bytes_as_given_and_the_time(served: Any) -> None:
    server, graph, client = served
    assert client.server_info['capabilities'] == ['clientPublish', 'parameters',
                                                  'parametersSubscribe', 'time']
    assert client.server_info['supportedEncodings'] == ['cdr']
    server.advertise('/disturbance/applied', WRENCH)
    assert wait_for(lambda: client.channel('/disturbance/applied') is not None, 10.0)
    channel = client.channel('/disturbance/applied')
    assert channel['schema'] == ros2msg_schema(WRENCH).decode()
    client.subscribe('/disturbance/applied')
    assert wait_for(lambda: ('subscribe', '/disturbance/applied') in graph.calls, 10.0)
    assert server.subscribed('/disturbance/applied')
    raw = wrench_bytes()
    server.forward('/disturbance/applied', raw, 5_000_000)
    server.broadcast_time(5_000_000)
    assert wait_for(lambda: client.messages['/disturbance/applied'] == [(5_000_000, raw)])
    assert wait_for(lambda: client.times == [5_000_000])
    server.unadvertise('/disturbance/applied')
    assert wait_for(lambda: ('unsubscribe', '/disturbance/applied') in graph.calls, 10.0)


def test_server_client_publish_allowed_refused_and_malformed(served: Any) -> None:
    server, graph, client = served
    client.advertise(1, '/disturbance/wrench', WRENCH)
    client.advertise(2, '/joint_states', 'sensor_msgs/msg/JointState')
    client.publish(1, wrench_bytes())
    client.publish(1, b'\x00\x01\x00\x00\x01')  # too short for a WrenchStamped
    client.publish(2, wrench_bytes())
    assert wait_for(lambda: len(client.error_statuses()) == 3, 10.0), client.error_statuses()
    assert wait_for(lambda: ('publish', ('/disturbance/wrench', wrench_bytes())) in graph.calls)
    assert ('advertise', ('/disturbance/wrench', WRENCH)) in graph.calls
    errors = client.error_statuses()
    assert errors[0].startswith('client publishing on /joint_states refused: not on')
    assert errors[1].startswith('a message on /disturbance/wrench refused: not a CDR '
                                f'{WRENCH}')
    assert errors[2].startswith('a message of client') and 'was not accepted' in errors[2]
    assert [c for c, _ in server.refusals] == ['client_advertise', 'client_publish',
                                               'client_publish']
    assert sum(1 for c in graph.calls if c[0] == 'publish') == 1


def test_server_parameters_answered_and_timed_out(served: Any) -> None:
    _, graph, client = served
    got = client.request_parameters('getParameters', 'g', parameterNames=['/n.kp', '/n.x'])
    assert got['parameters'] == [{'name': '/n.kp', 'type': 'float64', 'value': 2.5}]
    assert wait_for(lambda: '/n.x: no such' in client.error_statuses())
    put = client.request_parameters('setParameters', 's', parameters=[
        {'name': '/n.kp', 'value': 3.0, 'type': 'float64'}])
    assert put['parameters'] == [{'name': '/n.kp', 'type': 'float64', 'value': 3.0}]
    assert ('set', [('/n.kp', 3.0)]) in graph.calls
    graph.answer = False  # the nodes never answer: the request ends at its bound, said so
    client.send(op='getParameters', id='late', parameterNames=['/n.kp'])
    assert wait_for(lambda: any('no answer from the nodes within 1 s' in e
                                for e in client.error_statuses()), 30.0)


def test_a_stuck_client_loses_frames_for_itself_and_is_counted(served: Any) -> None:
    server, _, client = served
    stuck = FoxgloveClient(server.port, stuck=True)
    try:
        server.advertise('/joint_states', 'sensor_msgs/msg/JointState')
        assert wait_for(lambda: stuck.channel('/joint_states') is not None
                        and client.channel('/joint_states') is not None, 10.0)
        stuck.subscribe('/joint_states')
        client.subscribe('/joint_states')
        assert wait_for(lambda: server.subscribed('/joint_states'), 10.0)
        time.sleep(0.2)  # both subscriptions in (the server's own threads)
        stuck.stop_reading()
        payload = b'\x00\x01\x00\x00' + bytes(20_000)
        for i in range(2000):  # 40 MB: more than any socket buffers and the backlog of 8
            server.forward('/joint_states', payload, i)
        assert wait_for(lambda: server.events.counts['outbox_full_events'] >= 1, 30.0)
        warnings = [text for level, text in server.events.take() if level == 'WARN']
        assert any('does not keep up' in t for t in warnings), warnings
        # the reading client keeps up: it gets the newest message
        assert wait_for(lambda: client.messages['/joint_states'][-1:] == [(1999, payload)],
                        30.0)
    finally:
        stuck.close()


def layout_paths(config: Any) -> list[str]:
    """Every message path of a layout's panels (plots' paths, a raw view's topic path)."""
    out = []
    for panel in config['configById'].values():
        out += [p['value'] for p in panel.get('paths', [])]
        if 'topicPath' in panel:
            out.append(panel['topicPath'])
    return out


def field_type(msgtype: str, path: list[str]) -> Any:
    """The type of the field ``path`` (names, ``[i]`` for an element) in ``msgtype``; raises
    KeyError naming a field that is not there."""
    store = typestore()
    node: Any = (2, msgtype)
    for part in path:
        name, _, index = part.partition('[')
        if int(node[0]) != 2:
            raise KeyError(f'{part}: {node} has no fields')
        fields = dict(store.fielddefs[node[1]][1])
        node = fields[name]  # KeyError: no such field
        if index:
            assert int(node[0]) in (3, 4), f'{part}: not an array'
            node = node[1][0]
    return node


def test_the_shipped_layout_shows_graph_topics_and_their_fields() -> None:
    """config/foxglove/engraver_layout.json: its 3D panel on world with the machine and the
    workpiece, and every plotted path a field of the topic's type (live and in a bag the
    topics are the same names)."""
    import json

    from engraver_ros.paths import config_dir

    config = json.loads((config_dir() / 'foxglove' / 'engraver_layout.json').read_text())
    panels = config['configById']
    three_d = panels['3D!machine']
    assert three_d['followTf'] == 'world'
    assert set(three_d['topics']) == {'/machine/markers', '/workpiece/markers'}
    assert 'Parameters!nodes' in panels
    paths = layout_paths(config)
    assert len(paths) == 9
    for path in paths:
        topic, *fields = path.split('.')
        name = topic.lstrip('/')
        msgtype = TOPIC_TYPES[name]
        kind = int(field_type(msgtype, fields)[0])
        # a plotted value is a number; the program's line a whole status
        assert kind == (2 if path == '/nc/status.status[0]' else 1), path
    # the panels the layout arranges are those it configures
    def leaves(node: Any) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(node['second'])
    assert sorted(leaves(config['layout'])) == sorted(panels)
