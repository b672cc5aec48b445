"""Conversions between the core's values and the graph's messages (with input checks)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Transform, Twist, WrenchStamped
from trajectory_msgs.msg import (
    JointTrajectory,
    JointTrajectoryPoint,
    MultiDOFJointTrajectory,
    MultiDOFJointTrajectoryPoint,
)

from ..core import RodReference, TipSample
from ..core.kernel import Vec
from .common import JOINT_NAMES, BadMessage, read_joint_values, set_stamp, stamp_ns

__all__ = [
    'TIP_JOINT',
    'joint_reference_msg',
    'nc_status_msg',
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


def _vec(v: Any) -> Vec:
    """(x, y, z) of a Vector3 or Point as floats."""
    return (float(v.x), float(v.y), float(v.z))


#: nc/status levels: held is a warning (the program waits for a resume).
_NC_LEVELS = {'held': DiagnosticStatus.WARN}


def nc_status_msg(stamp: int, line: int, state: str, text: str, feed_scale: float,
                  program: str, sha256: str, end_step: int | None,
                  work_offset_m: tuple[float, float, float]) -> DiagnosticArray:
    """nc/status: the program line being executed from sample ``stamp`` [ns] on.

    One status named ``nc``: message = the line's text, hardware_id = the program file,
    values line, state (running, dwell, held, done, finished, unfinished), feed_scale
    [-], sha256, end_step (the run's last step as known when the references up to
    ``stamp`` were made; ``none`` while held), work_offset_m (G54 in base_link [m], JSON).
    """
    msg = DiagnosticArray()
    set_stamp(msg.header, stamp)
    status = DiagnosticStatus(level=_NC_LEVELS.get(state, DiagnosticStatus.OK), name='nc',
                              message=text, hardware_id=program)
    status.values = [KeyValue(key='line', value=str(line)), KeyValue(key='state', value=state),
                     KeyValue(key='feed_scale', value=repr(float(feed_scale))),
                     KeyValue(key='sha256', value=sha256),
                     KeyValue(key='end_step', value='none' if end_step is None
                              else str(end_step)),
                     KeyValue(key='work_offset_m',
                              value=json.dumps([float(x) for x in work_offset_m]))]
    msg.status = [status]
    return msg


def tip_reference_msg(stamp: int, sample: TipSample,
                      msg: MultiDOFJointTrajectory | None = None) -> MultiDOFJointTrajectory:
    """tip/reference: one point, position [m], velocity [m/s], acceleration [m/s^2].

    Args:
        msg: a message made by this function to fill again instead of a new one.
    """
    if msg is None:
        msg = MultiDOFJointTrajectory()
        msg.header.frame_id = 'base_link'
        msg.joint_names = [TIP_JOINT]
        point = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        tf.rotation.w = 1.0
        point.transforms, point.velocities, point.accelerations = [tf], [Twist()], [Twist()]
        msg.points = [point]
    set_stamp(msg.header, stamp)
    point = msg.points[0]
    t, v, a = (point.transforms[0].translation, point.velocities[0].linear,
               point.accelerations[0].linear)
    t.x, t.y, t.z = (float(x) for x in sample.position)
    v.x, v.y, v.z = (float(x) for x in sample.velocity)
    a.x, a.y, a.z = (float(x) for x in sample.acceleration)
    return msg


def read_tip_reference(msg: Any) -> tuple[int, Vec, Vec, Vec]:
    """Stamp [ns], position [m], velocity [m/s], acceleration [m/s^2] of a tip/reference.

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
    if not all(math.isfinite(v) for v in (*pos, *vel, *acc)):
        raise BadMessage(f'tip/reference: non-finite value (position {list(pos)}, '
                         f'velocity {list(vel)}, acceleration {list(acc)})')
    return stamp_ns(msg.header.stamp), pos, vel, acc


def joint_reference_msg(stamp: int, ref: RodReference | tuple[Iterable[float], ...],
                        msg: JointTrajectory | None = None) -> JointTrajectory:
    """joint_reference: one point of rod lengths [m], rates [m/s], accelerations [m/s^2].

    Args:
        ref: a RodReference or (lengths, rates, accelerations).
        msg: a message made by this function to fill again instead of a new one.
    """
    if msg is None:
        msg = JointTrajectory()
        msg.joint_names = list(JOINT_NAMES)
        msg.points = [JointTrajectoryPoint()]
    pos, vel, acc = (ref.positions, ref.velocities, ref.accelerations) \
        if isinstance(ref, RodReference) else ref
    set_stamp(msg.header, stamp)
    point = msg.points[0]
    point.positions = [float(v) for v in pos]
    point.velocities = [float(v) for v in vel]
    point.accelerations = [float(v) for v in acc]
    return msg


def read_joint_reference(msg: Any) -> tuple[int, tuple[Vec, Vec, Vec]]:
    """Stamp [ns] and the rod reference (lengths [m], rates [m/s], accelerations [m/s^2]).

    Raises:
        BadMessage: not exactly one point, wrong joints, or a non-finite value.
    """
    if len(msg.points) != 1:
        raise BadMessage(f'joint_reference: expected one point, got {len(msg.points)}')
    point = msg.points[0]
    names = msg.joint_names
    ref = (read_joint_values(names, point.positions, 'joint_reference.positions'),
           read_joint_values(names, point.velocities, 'joint_reference.velocities'),
           read_joint_values(names, point.accelerations, 'joint_reference.accelerations'))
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


def read_wrench(msg: Any) -> Vec:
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
    if not all(math.isfinite(v) for v in (*force, *torque)):
        raise BadMessage(f'disturbance/wrench: non-finite value {list(force)}')
    if any(v != 0.0 for v in torque):
        raise BadMessage('disturbance/wrench: a torque is not supported (force at the tip only)')
    return force
