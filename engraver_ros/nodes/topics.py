"""The graph's topics and their types, and subscriptions that decode raw CDR with rosbags."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile

from ..contract import BadMessage, graph_typestore
from .diagnostics import Diagnostics
from .qos import qos_events

__all__ = ['TOPIC_TYPES', 'message_type', 'subscribe_decoded']

#: Every topic of the graph (relative names resolve in the nodes' namespace) and its type.
TOPIC_TYPES: dict[str, str] = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    'tip/reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    'joint_reference': 'trajectory_msgs/msg/JointTrajectory',
    'joint_states': 'sensor_msgs/msg/JointState',
    'rod_forces/command': 'sensor_msgs/msg/JointState',
    'rod_forces/received': 'sensor_msgs/msg/JointState',
    'tip/state': 'geometry_msgs/msg/PoseStamped',
    'disturbance/wrench': 'geometry_msgs/msg/WrenchStamped',
    'disturbance/applied': 'geometry_msgs/msg/WrenchStamped',
    'disturbance/received': 'geometry_msgs/msg/WrenchStamped',
    'cutting/force': 'geometry_msgs/msg/WrenchStamped',
    'sensors/rod_1/wrench': 'geometry_msgs/msg/WrenchStamped',
    'sensors/rod_2/wrench': 'geometry_msgs/msg/WrenchStamped',
    'sensors/rod_3/wrench': 'geometry_msgs/msg/WrenchStamped',
    'sensors/tip_displacement': 'geometry_msgs/msg/Vector3Stamped',
    'sensors/gantry_encoders': 'sensor_msgs/msg/JointState',
    'machine/markers': 'visualization_msgs/msg/MarkerArray',
    'workpiece/markers': 'visualization_msgs/msg/MarkerArray',
    'nc/status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/rosout': 'rcl_interfaces/msg/Log',
}


def subscribe_decoded(node: Node, topic: str, callback: Callable[[Any], None], qos: QoSProfile,
                      on_bad: Callable[[str, BadMessage], None],
                      forward: Publisher | None = None) -> Any:
    """Subscribe to ``topic`` (a key of TOPIC_TYPES) and decode each message with rosbags.

    The message arrives as CDR bytes (``raw=True``) and rosbags' generated deserializer
    turns it into a dataclass with the message's field names, at about half the cost of
    rclpy's conversion for nested types (docs/graph.md, "Measured"). Float arrays arrive
    as numpy arrays.
    Bytes that do not decode are passed to ``on_bad('undecodable', error)``. ``forward``:
    a writer that publishes every message's bytes as received, accepted or not (after the
    callback).
    """
    msgtype = TOPIC_TYPES[topic]
    deserialize = graph_typestore().deserialize_cdr
    found = getattr(node, 'diagnostics', None)
    diagnostics: Diagnostics | None = found if isinstance(found, Diagnostics) else None

    def on_raw(raw: bytes) -> None:
        try:
            msg = deserialize(raw, msgtype)
        except Exception as err:  # rosbags raises assorted errors for truncated bytes
            if diagnostics is not None:
                diagnostics.receiving = (topic, None)
            on_bad('undecodable', BadMessage(f'{topic}: cannot decode {msgtype}: {err}'))
        else:
            if diagnostics is not None:  # a refusal names the topic and the message's stamp
                diagnostics.receiving = (topic, msg)
            callback(msg)
        if forward is not None:  # after the callback: off the critical path
            forward.publish(raw)

    return node.create_subscription(message_type(msgtype), topic, on_raw, qos, raw=True,
                                    event_callbacks=qos_events(node, topic))


def message_type(msgtype: str) -> Any:
    """The rclpy Python class of a ROS message type written ``pkg/msg/Type``.

    Raises:
        ValueError: The type is malformed or its package is not installed.
    """
    package, kind, name = [*msgtype.split('/'), '', '', ''][:3]
    if kind != 'msg' or not package or not name:
        raise ValueError(f'message type {msgtype!r} is not of the form pkg/msg/Type')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f'message type {msgtype} is not installed') from err

