"""The graph's message types: the generated module, the store built from it, and the choice
between it and the full Jazzy store."""

from __future__ import annotations

import numpy as np
import pytest

from engraver_ros import msgtypes
from engraver_ros.contract import graph_typestore, msgtypes_source, typestore, typestore_of
from engraver_ros.nodes.topics import TOPIC_TYPES


def test_the_shipped_msgtypes_module_is_what_the_generator_writes() -> None:
    """engraver_ros/msgtypes.py is rosbags' code of the graph's types (``make msgtypes``
    writes it again after a change of the topics or of rosbags)."""
    with open(msgtypes.__file__, encoding='utf-8') as f:
        shipped = f.read()
    assert shipped == msgtypes_source(TOPIC_TYPES.values()), 'run make msgtypes'


def test_the_graph_store_defines_every_topic_type_as_jazzy_does() -> None:
    """Every definition, the .msg text a bag embeds and its type hash are the full store's,
    for each topic's type; every type the graph store holds is one a topic's type holds."""
    graph, full = graph_typestore(), typestore()
    held: set[str] = set()
    for msgtype in set(TOPIC_TYPES.values()):
        text, _ = graph.generate_msgdef(msgtype, ros_version=2)
        assert text == full.generate_msgdef(msgtype, ros_version=2)[0], msgtype
        assert graph.hash_rihs01(msgtype) == full.hash_rihs01(msgtype), msgtype
        held.update(line.removeprefix('MSG: ').replace('/', '/msg/', 1)
                    for line in text.splitlines() if line.startswith('MSG: '))
        held.add(msgtype)
    assert set(graph.fielddefs) == held
    for name, definition in graph.fielddefs.items():
        assert definition == full.fielddefs[name], name


def test_a_message_serialized_by_one_store_reads_the_same_in_the_other() -> None:
    full, graph = typestore(), graph_typestore()
    types = full.types
    msg = types['sensor_msgs/msg/JointState'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=3, nanosec=7), frame_id='base'),
        name=['rod_1'], position=np.array([0.375]),
        velocity=np.array([-1.5]), effort=np.array([2e3]))
    raw = full.serialize_cdr(msg, 'sensor_msgs/msg/JointState')
    back = graph.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.name) == (3, 7, ['rod_1'])
    assert list(back.position) == [0.375] and list(back.effort) == [2e3]
    assert bytes(graph.serialize_cdr(back, 'sensor_msgs/msg/JointState')) == bytes(raw)


def test_a_type_off_the_graph_comes_from_the_full_store() -> None:
    assert typestore_of('sensor_msgs/msg/JointState') is graph_typestore()
    assert 'sensor_msgs/msg/Image' not in graph_typestore().fielddefs
    assert typestore_of('sensor_msgs/msg/Image') is typestore()


def test_the_generator_names_a_type_jazzy_does_not_have() -> None:
    with pytest.raises(ValueError, match='my_msgs/msg/Nope is not a ROS 2 Jazzy message'):
        msgtypes_source(['sensor_msgs/msg/JointState', 'my_msgs/msg/Nope'])
