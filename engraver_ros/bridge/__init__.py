"""The live Foxglove bridge's core, no rclpy: the WebSocket server and what it allows.

- ``schemas``: the ros2msg schema of a message type (from the bags' type store).
- ``parameters``: parameter names, values and types between the app and ROS 2.
- ``clients``: the listening address, the client-publish allow-list, the send buffer per
  client, the SDK's reports of slow clients.
- ``server``: BridgeServer: channels, sim time, parameters and client publishing as tasks
  for the node (:mod:`engraver_ros.nodes.foxglove_bridge`).
"""

from .clients import DEFAULT_BACKLOG, DEFAULT_CLIENT_TOPICS, LOCAL_HOST, ClientTopics, host_warning
from .schemas import UnknownTypeError, ros2msg_schema
from .server import PROTOCOL, BridgeServer, Graph, ParameterAnswer, clock_stamp_ns

__all__ = [
    'DEFAULT_BACKLOG',
    'DEFAULT_CLIENT_TOPICS',
    'LOCAL_HOST',
    'PROTOCOL',
    'BridgeServer',
    'ClientTopics',
    'Graph',
    'ParameterAnswer',
    'UnknownTypeError',
    'clock_stamp_ns',
    'host_warning',
    'ros2msg_schema',
]
