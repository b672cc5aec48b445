"""The hand codec of the fixed-layout messages against rclpy's own serialization."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Vector3Stamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from engraver_ros.contract import GANTRY_NAMES, JOINT_NAMES
from engraver_ros.nodes.codec import (
    JointStateCodec,
    NotThisLayout,
    StampedCodec,
    decode_clock,
    encode_clock,
)
from engraver_ros.nodes.messages import joint_state

RNG = np.random.default_rng(11)


def rclpy_bytes(msg: object) -> bytes:
    """rclpy's serialization: its alignment padding is not zeroed (it keeps what the
    buffer held; docs/conventions.md, "Serialized messages"), and it may add trailing bytes."""
    return bytes(serialize_message(msg))


def same_bytes(ours: bytes, theirs: bytes, padding: list[int]) -> None:
    """Ours equal rclpy's byte for byte except the padding, which ours zero."""
    assert len(theirs) >= len(ours)  # rclpy may add bytes of its buffer beyond the message
    pad = set(padding)
    assert [i for i in range(len(ours)) if i not in pad and ours[i] != theirs[i]] == []
    assert all(ours[i] == 0 for i in pad)


def random_stamp() -> int:
    return int(RNG.integers(0, 10**6)) * 1_000_000 + int(RNG.integers(0, 10**6))


@pytest.mark.parametrize('names', [JOINT_NAMES, GANTRY_NAMES, ('rod_1',)])
@pytest.mark.parametrize('frame', ['', 'world'])
def test_joint_state_bytes_are_rclpys(names: tuple[str, ...], frame: str) -> None:
    codec = JointStateCodec(names, frame)
    n = len(names)
    for fields in ((1, 1, 1), (1, 1, 0), (0, 0, 1), (1, 0, 0), (0, 0, 0)):
        for _ in range(20):
            stamp = random_stamp()
            arrays = [RNG.normal(0.0, 1e3, n).tolist() if f else [] for f in fields]
            arrays[0][:1] = [math.pi] if fields[0] else []
            ours = codec.encode(stamp, *arrays)
            msg = joint_state(stamp, *arrays)
            msg.name = list(names)
            msg.header.frame_id = frame
            theirs = rclpy_bytes(msg)
            same_bytes(ours, theirs, codec.padding((len(arrays[0]), len(arrays[1]),
                                                    len(arrays[2]))))
            back = deserialize_message(ours, JointState)
            assert list(back.name) == list(names) and back.header.frame_id == frame
            assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(stamp, 10**9)
            for got, want in zip((back.position, back.velocity, back.effort), arrays,
                                 strict=True):
                assert list(got) == want  # bit for bit
            assert codec.decode(ours) == (stamp, *(tuple(a) for a in arrays))
            assert codec.decode(theirs) == (stamp, *(tuple(a) for a in arrays))


def test_joint_state_special_values_pass_unchanged() -> None:
    codec = JointStateCodec(JOINT_NAMES)
    values = [math.nan, math.inf, -math.inf, -0.0, 5e-324]
    stamp, position, _, _ = codec.decode(codec.encode(7, values, [], []))
    assert stamp == 7
    assert struct.pack('<5d', *position) == struct.pack('<5d', *values)  # NaN too: the
    # nodes' content checks, not the codec, refuse them


def test_joint_state_of_another_layout_is_refused_for_the_general_decoder() -> None:
    codec = JointStateCodec(JOINT_NAMES)
    other = joint_state(5, [0.0] * 5)
    other.name = ['rod_1', 'rod_2', 'rod_3', 'gantry_x', 'gantry_y']  # valid, another order
    with pytest.raises(NotThisLayout, match='names'):
        codec.decode(rclpy_bytes(other))
    three = joint_state(5, [0.0] * 3)
    three.name = ['a', 'b', 'c']
    with pytest.raises(NotThisLayout):
        codec.decode(rclpy_bytes(three))
    odd = joint_state(5, [0.0] * 4)
    with pytest.raises(NotThisLayout, match='array of 4'):
        codec.decode(rclpy_bytes(odd))
    with pytest.raises(NotThisLayout):
        codec.decode(b'\x00\x01\x00\x00\x01')
    with pytest.raises(ValueError, match='need 0 or 5 values'):
        codec.encode(0, [1.0, 2.0])


def test_clock_bytes_are_rclpys() -> None:
    for _ in range(50):
        stamp = random_stamp()
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(stamp, 10**9)
        ours = encode_clock(stamp)
        theirs = rclpy_bytes(msg)
        same_bytes(ours, theirs, [])
        assert deserialize_message(ours, Clock) == msg
        assert decode_clock(ours) == decode_clock(theirs) == stamp
    with pytest.raises(NotThisLayout):
        decode_clock(b'\x00\x00\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00')



@pytest.mark.parametrize('frame', ['', 'world', 'rod_1', 'tool_tip', 'base_link'])
def test_stamped_bytes_are_rclpys(frame: str) -> None:
    """WrenchStamped, Vector3Stamped and PoseStamped: the header, then their doubles."""
    for count, make in ((6, wrench_of), (3, vector_of), (7, pose_of)):
        codec = StampedCodec(frame, count)
        for _ in range(20):
            stamp = random_stamp()
            values = RNG.normal(0.0, 1e3, count).tolist()
            values[:1] = [-0.0]
            msg = make(values)
            msg.header.frame_id = frame
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            ours = codec.encode(stamp, values)
            same_bytes(ours, rclpy_bytes(msg), codec.padding())
            back = deserialize_message(ours, type(msg))
            assert back.header.frame_id == frame
            assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(stamp, 10**9)
            same_bytes(ours, rclpy_bytes(back), codec.padding())  # bit for bit (-0.0 too)
    with pytest.raises(struct.error):
        StampedCodec('world', 3).encode(0, [1.0, 2.0])


def wrench_of(v: list[float]) -> WrenchStamped:
    msg = WrenchStamped()
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = v
    return msg


def vector_of(v: list[float]) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.y, msg.vector.z = v
    return msg


def pose_of(v: list[float]) -> PoseStamped:
    msg = PoseStamped()
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = v
    return msg
