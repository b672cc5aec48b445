"""Conversions between the core's arrays and the graph's messages (with input checks)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from geometry_msgs.msg import PointStamped, Transform, Twist, WrenchStamped
from trajectory_msgs.msg import (
    JointTrajectory,
    JointTrajectoryPoint,
    MultiDOFJointTrajectory,
    MultiDOFJointTrajectoryPoint,
)

from ..core import RodReference, TipSample
from .common import JOINT_NAMES, BadMessage, read_joint_values, set_stamp, stamp_ns, to_time

__all__ = [
    'TIP_JOINT',
    'joint_reference_msg',
    'point_msg',
    'read_joint_reference',
    'read_tip_reference',
    'read_wrench',
    'tip_reference_msg',
    'wrench_msg',
]

#: Joint name of the tool tip in tip/reference.
TIP_JOINT = 'tool_tip'
#: Frames a disturbance wrench may be given in (axes of base_link, applied at the tip).
WRENCH_FRAMES = ('', 'tool_tip', 'base_link')


def _vec(v: Sequence[float]) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)  # type: ignore[attr-defined]


def tip_reference_msg(stamp: int, sample: TipSample) -> MultiDOFJointTrajectory:
    """tip/reference: one point, position [m], velocity [m/s], acceleration [m/s^2]."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = 'base_link'
    msg.joint_names = [TIP_JOINT]
    point = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in sample.position)
    tf.rotation.w = 1.0
    vel, acc = Twist(), Twist()
    vel.linear.x, vel.linear.y, vel.linear.z = (float(v) for v in sample.velocity)
    acc.linear.x, acc.linear.y, acc.linear.z = (float(v) for v in sample.acceleration)
    point.transforms, point.velocities, point.accelerations = [tf], [vel], [acc]
    msg.points = [point]
    return msg


def read_tip_reference(msg: MultiDOFJointTrajectory) -> tuple[int, np.ndarray, np.ndarray,
                                                             np.ndarray]:
    """Stamp [ns], position, velocity, acceleration of a tip/reference message.

    Raises:
        BadMessage: not one tool_tip point with position, velocity and acceleration, or
            a value that is not finite.
    """
    if list(msg.joint_names) != [TIP_JOINT] or len(msg.points) != 1:
        raise BadMessage(f'tip/reference: expected one point of joint {TIP_JOINT!r}, got '
                         f'{list(msg.joint_names)} with {len(msg.points)} points')
    point = msg.points[0]
    if len(point.transforms) != 1 or len(point.velocities) != 1 \
            or len(point.accelerations) != 1:
        raise BadMessage('tip/reference: the point needs one transform, velocity and '
                         'acceleration')
    pos = _vec(point.transforms[0].translation)
    vel = _vec(point.velocities[0].linear)
    acc = _vec(point.accelerations[0].linear)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))):
        raise BadMessage(f'tip/reference: non-finite value (position {pos.tolist()}, '
                         f'velocity {vel.tolist()}, acceleration {acc.tolist()})')
    return stamp_ns(msg.header.stamp), pos, vel, acc


def joint_reference_msg(stamp: int, ref: RodReference) -> JointTrajectory:
    """joint_reference: one point of rod lengths [m], rates [m/s], accelerations [m/s^2]."""
    msg = JointTrajectory()
    msg.header.stamp = to_time(stamp)
    msg.joint_names = list(JOINT_NAMES)
    point = JointTrajectoryPoint()
    point.positions = [float(v) for v in ref.positions]
    point.velocities = [float(v) for v in ref.velocities]
    point.accelerations = [float(v) for v in ref.accelerations]
    msg.points = [point]
    return msg


def read_joint_reference(msg: JointTrajectory) -> tuple[int, RodReference]:
    """Stamp [ns] and the rod reference of a joint_reference message.

    Raises:
        BadMessage: not exactly one point, wrong joints, or a non-finite value.
    """
    if len(msg.points) != 1:
        raise BadMessage(f'joint_reference: expected one point, got {len(msg.points)}')
    point = msg.points[0]
    names = list(msg.joint_names)
    ref = RodReference(read_joint_values(names, point.positions, 'joint_reference.positions'),
                       read_joint_values(names, point.velocities, 'joint_reference.velocities'),
                       read_joint_values(names, point.accelerations,
                                         'joint_reference.accelerations'))
    return stamp_ns(msg.header.stamp), ref


def point_msg(stamp: int, position: Iterable[float], frame: str = 'base_link',
              msg: PointStamped | None = None) -> PointStamped:
    """A PointStamped [m] (``msg``: one to fill instead of a new one)."""
    if msg is None:
        msg = PointStamped()
        msg.header.frame_id = frame
    set_stamp(msg.header, stamp)
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in position)
    return msg


def wrench_msg(stamp: int, force: Iterable[float], frame: str,
               msg: WrenchStamped | None = None) -> WrenchStamped:
    """A WrenchStamped with a force [N] and no torque (``msg``: one to fill)."""
    if msg is None:
        msg = WrenchStamped()
        msg.header.frame_id = frame
    set_stamp(msg.header, stamp)
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(v) for v in force)
    return msg


def read_wrench(msg: WrenchStamped) -> np.ndarray:
    """The force [N] of a disturbance wrench given at the tool tip in base_link's axes.

    Raises:
        BadMessage: another frame, a torque (the model takes a force at the tip only), or
            a non-finite value.
    """
    if msg.header.frame_id not in WRENCH_FRAMES:
        raise BadMessage(f'disturbance/wrench: frame {msg.header.frame_id!r} is not one of '
                         f'{WRENCH_FRAMES} (a force at the tool tip, base_link axes)')
    force = _vec(msg.wrench.force)
    torque = _vec(msg.wrench.torque)
    if not (np.all(np.isfinite(force)) and np.all(np.isfinite(torque))):
        raise BadMessage(f'disturbance/wrench: non-finite value {force.tolist()}')
    if np.any(torque != 0.0):
        raise BadMessage('disturbance/wrench: a torque is not supported (force at the tip only)')
    return force
