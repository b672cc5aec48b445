"""The column reading of a topic against the per-message path (rosbags, then the checks)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore

from engraver_ros.analysis.checks import Rejected, Sample, decode
from engraver_ros.analysis.columns import read_columns
from engraver_ros.contract import GANTRY_NAMES, JOINT_NAMES, ROD_NAMES
from engraver_ros.core.trajectory import TipSample
from engraver_ros.nodes.messages import joint_state, pose_msg, tip_reference_msg, wrench_msg

TS = get_typestore(Stores.ROS2_JAZZY)
RNG = np.random.default_rng(5)
N = 40
#: Rows of every stream made odd (index -> what is odd about it).
ODD = {5: 'nan', 9: 'frame', 13: 'padding', 17: 'signed_zero', 21: 'quaternion', 25: 'names'}


def rosbags_bytes(msg: object, msgtype: str) -> bytes:
    """rclpy's message as rosbags writes it (its padding zeroed)."""
    return bytes(TS.serialize_cdr(TS.deserialize_cdr(bytes(serialize_message(msg)), msgtype),
                                  msgtype))


def rewritten(raw: bytes, msgtype: str) -> bytes:
    """The bytes as rosbags reads and writes them again."""
    return bytes(TS.serialize_cdr(TS.deserialize_cdr(raw, msgtype), msgtype))


def is_padding(raw: bytes, i: int, msgtype: str) -> bool:
    """Whether byte ``i`` is alignment padding: zero, and read the same when set."""
    try:
        return raw[i] == 0 and rewritten(raw[:i] + b'\x01' + raw[i + 1:], msgtype) == raw
    except Exception:  # rosbags raises assorted errors for bytes that are not a message
        return False


def stamp(k: int) -> int:
    return 1_000_000 * k + 7 * 10**9


def values(k: int, n: int, odd: str) -> list[float]:
    out = list(RNG.normal(size=n))
    if odd == 'nan':
        out[n // 2] = math.nan
    if odd == 'signed_zero':
        out[0] = -0.0
    return out


def joint_states(names: tuple[str, ...]) -> list[object]:
    msgs = []
    for k in range(N):
        odd = ODD.get(k, '')
        n = len(names)
        msg = joint_state(stamp(k), values(k, n, odd), values(k, n, ''), values(k, n, ''))
        msg.name = list(names)
        if odd == 'names':  # the same length, another order
            msg.name = [names[1], names[0], *names[2:]]
        if odd == 'frame':
            msg.header.frame_id = 'elsewhere'
        msgs.append(msg)
    return msgs


def poses() -> list[object]:
    msgs = []
    for k in range(N):
        odd = ODD.get(k, '')
        alpha, beta = (0.0, 0.0) if k % 3 == 0 else RNG.normal(scale=0.1, size=2)
        msg = pose_msg(stamp(k), values(k, 3, odd), float(alpha), float(beta))
        if odd == 'quaternion':  # not a unit quaternion: the checks refuse it
            msg.pose.orientation.w = 2.0
        if odd == 'frame':
            msg.header.frame_id = 'elsewhere'
        msgs.append(msg)
    return msgs


def wrenches() -> list[object]:
    return [wrench_msg(stamp(k), values(k, 3, ODD.get(k, '')),
                       'elsewhere' if ODD.get(k) == 'frame' else 'world') for k in range(N)]


def references() -> list[object]:
    msgs = []
    for k in range(N):
        odd = ODD.get(k, '')
        p = values(k, 3, odd)
        sample = TipSample(k * 1e-3, np.array(p), RNG.normal(size=3), RNG.normal(size=3))
        tilts = None if k % 2 else tuple(RNG.normal(scale=0.05, size=6))
        msg = tip_reference_msg(stamp(k), sample, tilts=tilts)
        if odd == 'frame':
            msg.header.frame_id = 'elsewhere'
        msgs.append(msg)
    return msgs


STREAMS = {
    'joint_states': ('/joint_states', 'sensor_msgs/msg/JointState', joint_states(JOINT_NAMES)),
    'joint_states_shuffled': ('/joint_states', 'sensor_msgs/msg/JointState',
                              joint_states((*ROD_NAMES, *GANTRY_NAMES))),
    'head_only': ('/joint_states', 'sensor_msgs/msg/JointState', joint_states(ROD_NAMES)),
    'commands': ('/rod_forces/command', 'sensor_msgs/msg/JointState',
                 joint_states(JOINT_NAMES)),
    'tip_state': ('/tip/state', 'geometry_msgs/msg/PoseStamped', poses()),
    'disturbance': ('/disturbance/applied', 'geometry_msgs/msg/WrenchStamped', wrenches()),
    'reference': ('/tip/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
                  references()),
}


def one_by_one(topic: str, raw: bytes, msgtype: str, index: int) -> Sample | None:
    """The per-message path: rosbags' deserialization, then the checks."""
    try:
        return decode(topic, TS.deserialize_cdr(raw, msgtype), index)
    except Rejected:
        return None


def bits(sample: Sample) -> tuple[int, bytes, int, int]:
    """A sample as its stamp, its values' bytes (NaN, -0.0 told apart) and its shape."""
    flat = (*sample.first, *sample.second)
    return sample.stamp, struct.pack(f'<{len(flat)}d', *flat), len(sample.first), sample.index


@pytest.mark.parametrize('name', list(STREAMS))
def test_columns_equal_the_per_message_path_and_leave_the_odd_rows_to_it(name: str) -> None:
    topic, msgtype, msgs = STREAMS[name]
    raws = [rosbags_bytes(m, msgtype) for m in msgs]
    padded = bytearray(raws[13])  # a padding byte set (rclpy leaves padding as it was)
    pads = [i for i in range(4, len(padded)) if is_padding(raws[13], i, msgtype)]
    assert pads, 'the message has alignment padding'
    padded[pads[0]] = 1
    raws[13] = bytes(padded)

    columns = read_columns(topic, raws, msgtype, TS.deserialize_cdr, TS.serialize_cdr)

    expected = {i: one_by_one(topic, raw, msgtype, i) for i, raw in enumerate(raws)}
    for i, sample in columns.items():
        assert expected[i] is not None, f'row {i} ({ODD.get(i)}) read but the checks refuse it'
        assert bits(sample) == bits(expected[i])
    left = {5, 9, 13}  # a NaN, another frame (another length), a padding byte set
    if topic == '/tip/state':
        left.add(21)  # a quaternion the checks refuse
    if msgtype == 'sensor_msgs/msg/JointState':
        left.add(25)  # the names in another order
    assert set(columns) == set(range(N)) - left, 'every other row is read as columns'
    assert 17 in columns, 'a signed zero is a value like any other'


def test_a_stream_whose_first_message_is_refused_is_left_whole_to_the_per_message_path() -> None:
    topic, msgtype, msgs = STREAMS['tip_state']
    raws = [rosbags_bytes(m, msgtype) for m in msgs[21:]]  # row 21: not a unit quaternion
    assert read_columns(topic, raws, msgtype, TS.deserialize_cdr, TS.serialize_cdr) == {}
    assert read_columns(topic, [b'\x00\x01\x00\x00\x01'], msgtype, TS.deserialize_cdr,
                        TS.serialize_cdr) == {}
