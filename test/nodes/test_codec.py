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
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from engraver_ros.contract import GANTRY_NAMES, JOINT_NAMES, TIP_JOINT
from engraver_ros.core import TipSample
from engraver_ros.nodes.codec import (
    FixedCodec,
    JointStateCodec,
    NotThisLayout,
    decode_clock,
    encode_clock,
    joint_trajectory_codec,
    stamped_codec,
    tip_reference_codec,
)
from engraver_ros.nodes.messages import (
    WORLD_FRAME,
    joint_reference_msg,
    joint_state,
    pose_msg,
    pose_values,
    tip_reference_msg,
    wrench_msg,
    wrench_values,
)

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
        codec = stamped_codec(frame, count)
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
    with pytest.raises(ValueError, match='3 values needed, got 2'):
        stamped_codec('world', 3).encode(0, [1.0, 2.0])
    with pytest.raises(ValueError, match="unknown part 'float32'"):
        FixedCodec(('float32', 1))


@pytest.mark.parametrize('names', [JOINT_NAMES, GANTRY_NAMES, ('rod_1',)])
def test_joint_trajectory_bytes_are_rclpys(names: tuple[str, ...]) -> None:
    """joint_reference: one point, positions, velocities, accelerations by name."""
    codec = joint_trajectory_codec(names)
    n = len(names)
    for _ in range(20):
        stamp = random_stamp()
        ref = [RNG.normal(0.0, 1.0, n).tolist() for _ in range(3)]
        msg = joint_reference_msg(stamp, (ref[0], ref[1], ref[2]))
        msg.joint_names = list(names)
        ours = codec.encode(stamp, [*ref[0], *ref[1], *ref[2]])
        same_bytes(ours, rclpy_bytes(msg), codec.padding())
        back = deserialize_message(ours, JointTrajectory)
        assert list(back.joint_names) == list(names) and len(back.points) == 1
        assert [list(back.points[0].positions), list(back.points[0].velocities),
                list(back.points[0].accelerations)] == ref


@pytest.mark.parametrize('tilted', [False, True])
def test_tip_reference_bytes_are_rclpys(tilted: bool) -> None:
    """tip/reference: the transform, then the velocity and acceleration twists."""
    codec = tip_reference_codec(WORLD_FRAME, TIP_JOINT)
    for _ in range(20):
        stamp = random_stamp()
        p, v, a = (RNG.normal(0.0, 1.0, 3) for _ in range(3))
        tilts = tuple(RNG.normal(0.0, 0.2, 6).tolist()) if tilted else None
        msg = tip_reference_msg(stamp, TipSample(0.0, p, v, a), tilts=tilts)
        point = msg.points[0]
        tf, vel, acc = point.transforms[0], point.velocities[0], point.accelerations[0]
        values = [tf.translation.x, tf.translation.y, tf.translation.z, tf.rotation.x,
                  tf.rotation.y, tf.rotation.z, tf.rotation.w, vel.linear.x, vel.linear.y,
                  vel.linear.z, vel.angular.x, vel.angular.y, vel.angular.z, acc.linear.x,
                  acc.linear.y, acc.linear.z, acc.angular.x, acc.angular.y, acc.angular.z]
        ours = codec.encode(stamp, values)
        same_bytes(ours, rclpy_bytes(msg), codec.padding())
        back = deserialize_message(ours, MultiDOFJointTrajectory)
        assert back.header.frame_id == WORLD_FRAME and list(back.joint_names) == [TIP_JOINT]
        assert back.points[0].transforms[0].translation.x == p[0]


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


def test_the_plants_packed_tip_and_wrench_are_pose_msg_and_wrench_msg() -> None:
    """tip/state and a force-only wrench as the plant packs them (pose_values and
    wrench_values through stamped_codec) are the message builders' bytes."""
    for _ in range(20):
        stamp = random_stamp()
        tip, force = RNG.normal(0.0, 0.3, 3).tolist(), RNG.normal(0.0, 1e3, 3).tolist()
        alpha, beta = RNG.normal(0.0, 0.3, 2).tolist()
        codec = stamped_codec(WORLD_FRAME, 7)
        same_bytes(codec.encode(stamp, pose_values(tip, alpha, beta)),
                   rclpy_bytes(pose_msg(stamp, tip, alpha, beta)), codec.padding())
        codec = stamped_codec('tool_tip', 6)
        same_bytes(codec.encode(stamp, wrench_values(force)),
                   rclpy_bytes(wrench_msg(stamp, force, 'tool_tip')), codec.padding())
