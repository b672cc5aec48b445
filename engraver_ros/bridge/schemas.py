"""The ros2msg schemas the bridge advertises with each topic, from the bags' type store."""

from __future__ import annotations

from functools import cache

from ..contract import typestore_of

__all__ = ['MESSAGE_ENCODING', 'SCHEMA_ENCODING', 'UnknownTypeError', 'decode', 'ros2msg_schema']

#: How the messages travel: CDR as the graph's writers serialized them (with the 4-byte
#: encapsulation header), forwarded as received.
MESSAGE_ENCODING = 'cdr'
#: How a schema is written: the .msg text with its dependencies after lines of '=' (as
#: rosbag2 and foxglove_bridge write it).
SCHEMA_ENCODING = 'ros2msg'


class UnknownTypeError(ValueError):
    """A message type the bridge has no definition of (not in the ROS 2 Jazzy type store)."""


@cache
def ros2msg_schema(msgtype: str) -> bytes:
    """The ros2msg definition of ``msgtype`` (``pkg/msg/Type``), UTF-8.

    Raises:
        UnknownTypeError: the type store does not know ``msgtype``.
    """
    store = typestore_of(msgtype)
    if msgtype not in store.fielddefs:
        raise UnknownTypeError(f'no definition of message type {msgtype} (the bridge knows the '
                               'ROS 2 Jazzy standard messages)')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text.encode('utf-8')


def decode(raw: bytes, msgtype: str) -> object:
    """``raw`` CDR bytes as a message of ``msgtype`` (rosbags' dataclass).

    Raises:
        UnknownTypeError: the type is not known.
        ValueError: the bytes are not a ``msgtype`` message (the reason named).
    """
    ros2msg_schema(msgtype)  # an unknown type is named as such
    try:
        return typestore_of(msgtype).deserialize_cdr(raw, msgtype)
    except Exception as err:  # rosbags raises assorted errors for bytes that do not fit
        raise ValueError(f'not a CDR {msgtype}: {type(err).__name__}: {err}') from err
