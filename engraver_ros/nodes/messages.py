"""Conversions between the core's values and the graph's messages (with input checks)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, Transform, Twist, WrenchStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import (
    JointTrajectory,
    JointTrajectoryPoint,
    MultiDOFJointTrajectory,
    MultiDOFJointTrajectoryPoint,
)

from ..contract import (
    JOINT_NAMES,
    TIP_JOINT,
    BadMessage,
    graph_typestore,
    read_joint_values,
    stamp_ns,
)
from ..core import TipSample
from ..core.kernel import Vec
from ..core.machine_kinematics import tilts_of_quaternion, tool_quaternion
from .stamps import set_stamp

__all__ = [
    'WORLD_FRAME',
    'ToolPart',
    'ToolTilts',
    'joint_reference_msg',
    'joint_state',
    'nc_status_cdr',
    'nc_status_msg',
    'point_msg',
    'pose_msg',
    'pose_values',
    'read_joint_reference',
    'read_push',
    'read_tip_reference',
    'read_tool_reference',
    'read_wrench',
    'tip_reference_msg',
    'tip_reference_values',
    'tool_tilts',
    'wrench_msg',
    'wrench_values',
]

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


def nc_status_cdr(msg: DiagnosticArray) -> bytes:
    """``msg`` serialized (CDR, little endian) with zero padding, to publish as it is.

    nc/status is volatile: its writer recycles the buffers of acknowledged samples, and
    rmw's serializer skips the alignment padding after a string, so the padding would
    hold a former status's bytes and a run's bag would differ from a run's of the same
    statuses. rosbags' serializer writes zeros there.
    """
    store = graph_typestore()
    types = store.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=msg.header.stamp.sec,
                                                   nanosec=msg.header.stamp.nanosec),
        frame_id=msg.header.frame_id)
    status = [types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=int.from_bytes(s.level, 'little') if isinstance(s.level, bytes) else int(s.level),
        name=s.name, message=s.message, hardware_id=s.hardware_id,
        values=[types['diagnostic_msgs/msg/KeyValue'](key=kv.key, value=kv.value)
                for kv in s.values]) for s in msg.status]
    array = types['diagnostic_msgs/msg/DiagnosticArray'](header=header, status=status)
    return bytes(store.serialize_cdr(array, 'diagnostic_msgs/msg/DiagnosticArray'))


#: Frame of tip/reference and tip/state: world (= base_link with the gantry at home).
WORLD_FRAME = 'world'
#: The tool's tilts and their rates and accelerations in tip/reference: alpha, beta
#: [rad], (alpha', beta') [rad/s], (alpha'', beta'') [rad/s^2].
ToolTilts = tuple[float, float, float, float, float, float]


def tip_reference_msg(stamp: int, sample: TipSample,
                      msg: MultiDOFJointTrajectory | None = None,
                      tilts: ToolTilts | None = None) -> MultiDOFJointTrajectory:
    """tip/reference: one point of joint ``tool_tip`` in ``world``.

    The transform's translation is the tip [m], its rotation the tool's orientation
    R = Rx(alpha) Ry(beta) (identity: a vertical tool, and the head_only reference, whose
    tilts the head's kinematics fix); velocities[0].linear the tip's velocity [m/s] and
    .angular (alpha', beta', 0) the tilt rates [rad/s] (not the angular velocity vector);
    accelerations[0] likewise [m/s^2, rad/s^2].

    Args:
        tilts: (alpha, beta, alpha', beta', alpha'', beta''); None: identity and zeros.
        msg: a message made by this function to fill again instead of a new one.
    """
    if msg is None:
        msg = MultiDOFJointTrajectory()
        msg.header.frame_id = WORLD_FRAME
        msg.joint_names = [TIP_JOINT]
        point = MultiDOFJointTrajectoryPoint()
        point.transforms, point.velocities, point.accelerations = [Transform()], [Twist()], \
            [Twist()]
        msg.points = [point]
    set_stamp(msg.header, stamp)
    point = msg.points[0]
    tf, vel, acc = point.transforms[0], point.velocities[0], point.accelerations[0]
    (tf.translation.x, tf.translation.y, tf.translation.z, tf.rotation.x, tf.rotation.y,
     tf.rotation.z, tf.rotation.w, vel.linear.x, vel.linear.y, vel.linear.z, vel.angular.x,
     vel.angular.y, vel.angular.z, acc.linear.x, acc.linear.y, acc.linear.z, acc.angular.x,
     acc.angular.y, acc.angular.z) = tip_reference_values(sample, tilts)
    return msg


def tip_reference_values(sample: TipSample, tilts: ToolTilts | None = None) -> list[float]:
    """tip/reference's 19 values in field order (as :func:`tip_reference_msg` fills them
    and ``codec.tip_reference_codec`` packs them): the transform (the tip [m], the rotation
    x, y, z, w), the velocity twist (the tip's [m/s]; alpha', beta', 0 [rad/s]), the
    acceleration twist (likewise, [m/s^2], [rad/s^2])."""
    p, v, a = (tuple(float(x) for x in vec)
               for vec in (sample.position, sample.velocity, sample.acceleration))
    if tilts is None:
        return [*p, 0.0, 0.0, 0.0, 1.0, *v, 0.0, 0.0, 0.0, *a, 0.0, 0.0, 0.0]
    q = tool_quaternion(float(tilts[0]), float(tilts[1]))
    return [*p, *q, *v, float(tilts[2]), float(tilts[3]), 0.0,
            *a, float(tilts[4]), float(tilts[5]), 0.0]


#: The orientation part of a tip/reference: quaternion (x, y, z, w), tilt rates and
#: tilt accelerations (x, y, z) as carried (see :func:`tip_reference_msg`).
ToolPart = tuple[tuple[float, float, float, float], Vec, Vec]


def read_tip_reference(msg: Any) -> tuple[int, Vec, Vec, Vec]:
    """Stamp [ns], position [m], velocity [m/s], acceleration [m/s^2] of a tip/reference.

    Raises:
        BadMessage: not one tool_tip point with position, velocity and acceleration, or
            a value that is not finite.
    """
    stamp, pos, vel, acc, _ = read_tool_reference(msg)
    return stamp, pos, vel, acc


def read_tool_reference(msg: Any) -> tuple[int, Vec, Vec, Vec, ToolPart]:
    """:func:`read_tip_reference` with the orientation part (quaternion, tilt rates and
    accelerations as carried, see :func:`tip_reference_msg`).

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
    tf = point.transforms[0]
    pos = _vec(tf.translation)
    vel = _vec(point.velocities[0].linear)
    acc = _vec(point.accelerations[0].linear)
    r = tf.rotation
    quat = (float(r.x), float(r.y), float(r.z), float(r.w))
    rates = _vec(point.velocities[0].angular)
    taccs = _vec(point.accelerations[0].angular)
    if not all(math.isfinite(v) for v in (*pos, *vel, *acc, *quat, *rates, *taccs)):
        raise BadMessage(f'tip/reference: non-finite value (position {list(pos)}, '
                         f'velocity {list(vel)}, acceleration {list(acc)}, rotation '
                         f'{list(quat)})')
    return stamp_ns(msg.header.stamp), pos, vel, acc, (quat, rates, taccs)


def tool_tilts(part: ToolPart, mode: str) -> ToolTilts | None:
    """The reference tilts of a tip/reference's orientation part, for kinematics ``mode``.

    ``head_only``: the head's kinematics fix the tilts, so the rotation must be the
    identity and the tilt rates and accelerations zero (returns None). ``tcp``: the
    tilts of the rotation's tool axis and the carried rates and accelerations.

    Raises:
        BadMessage: a rotation in head_only, a non-unit or downward rotation, or a
            non-zero third (z) rate or acceleration component.
    """
    quat, rates, taccs = part
    if mode == 'head_only':
        if quat != (0.0, 0.0, 0.0, 1.0) or any(v != 0.0 for v in (*rates, *taccs)):
            raise BadMessage(f'tip/reference: a tool rotation {list(quat)} (or tilt rate) in '
                             'head_only mode, where the head\'s tilts follow the tip '
                             '(machine.kinematics tcp takes tilts)', 'head_only_tilt')
        return None
    if rates[2] != 0.0 or taccs[2] != 0.0:
        raise BadMessage('tip/reference: angular z of the velocity or acceleration must be 0 '
                         '(the fields carry the tilt rates alpha\', beta\')', 'bad_tilt_rate')
    try:
        alpha, beta = tilts_of_quaternion(*quat)
    except ValueError as err:
        raise BadMessage(f'tip/reference: {err}', 'bad_rotation') from err
    return (alpha, beta, rates[0], rates[1], taccs[0], taccs[1])


def joint_state(stamp: int, positions: Iterable[float] = (), velocities: Iterable[float] = (),
                efforts: Iterable[float] = (), msg: JointState | None = None) -> JointState:
    """A JointState of the five joints (:data:`JOINT_NAMES`) stamped ``stamp`` [ns] (m, m/s, N).

    Args:
        msg: a message to fill instead of a new one (saves its construction on hot paths).
    """
    if msg is None:
        msg = JointState()
        msg.name = list(JOINT_NAMES)
    set_stamp(msg.header, stamp)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    msg.effort = [float(v) for v in efforts]
    return msg


def pose_msg(stamp: int, position: Iterable[float], alpha: float, beta: float,
             frame: str = WORLD_FRAME, msg: PoseStamped | None = None) -> PoseStamped:
    """tip/state: the true tip [m] and the tool's orientation Rx(alpha) Ry(beta) [rad].

    Args:
        msg: a message made by this function to fill again instead of a new one.
    """
    if msg is None:
        msg = PoseStamped()
        msg.header.frame_id = frame
    set_stamp(msg.header, stamp)
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = pose_values(position, alpha, beta)
    return msg


def pose_values(position: Iterable[float], alpha: float, beta: float) -> list[float]:
    """tip/state's 7 values in field order (as :func:`pose_msg` fills them and
    ``codec.stamped_codec(frame, 7)`` packs them): the tip [m], then the orientation
    Rx(alpha) Ry(beta) [rad] as the quaternion x, y, z, w."""
    return [*(float(v) for v in position), *tool_quaternion(alpha, beta)]


def joint_reference_msg(stamp: int, ref: tuple[Iterable[float], ...],
                        msg: JointTrajectory | None = None) -> JointTrajectory:
    """joint_reference: one point of the five joints (:data:`JOINT_NAMES`): positions [m],
    rates [m/s], accelerations [m/s^2].

    Args:
        ref: (positions, rates, accelerations), five values each.
        msg: a message made by this function to fill again instead of a new one.
    """
    if msg is None:
        msg = JointTrajectory()
        msg.joint_names = list(JOINT_NAMES)
        msg.points = [JointTrajectoryPoint()]
    pos, vel, acc = ref
    set_stamp(msg.header, stamp)
    point = msg.points[0]
    point.positions = [float(v) for v in pos]
    point.velocities = [float(v) for v in vel]
    point.accelerations = [float(v) for v in acc]
    return msg


Vec5 = tuple[float, float, float, float, float]


def read_joint_reference(msg: Any, mode: str = 'tcp') -> tuple[int, tuple[Vec5, Vec5, Vec5]]:
    """Stamp [ns] and the joint reference (positions [m], rates [m/s], accelerations
    [m/s^2], five each in :data:`JOINT_NAMES` order), the joints by name as
    ``contract.read_joint_values`` reads them in kinematic mode ``mode``.

    Raises:
        BadMessage: not exactly one point, wrong joints, or a non-finite value.
    """
    if len(msg.points) != 1:
        raise BadMessage(f'joint_reference: expected one point, got {len(msg.points)}')
    point = msg.points[0]
    names = msg.joint_names
    ref = (read_joint_values(names, point.positions, 'joint_reference.positions', mode),
           read_joint_values(names, point.velocities, 'joint_reference.velocities', mode),
           read_joint_values(names, point.accelerations, 'joint_reference.accelerations',
                             mode))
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
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = wrench_values(force)
    return msg


def wrench_values(force: Iterable[float]) -> list[float]:
    """A force-only wrench's 6 values in field order (as :func:`wrench_msg` fills them and
    ``codec.stamped_codec(frame, 6)`` packs them): the force [N], then a zero torque."""
    return [*(float(v) for v in force), 0.0, 0.0, 0.0]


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


def read_push(msg: Any, current_ns: int, window_s: float, max_n: float) -> Vec:
    """A push from outside (disturbance/wrench): its force [N] (:func:`read_wrench`),
    unstamped (stamp 0, as from a terminal) or stamped within ``window_s`` [s] of the
    plant's step ``current_ns`` [ns], and no larger than ``max_n`` [N].

    Raises:
        BadMessage: what read_wrench refuses, a stamp out of the window, or too large.
    """
    force = read_wrench(msg)
    stamp = stamp_ns(msg.header.stamp)
    if stamp != 0 and abs(stamp - current_ns) > window_s * 1e9:
        raise BadMessage(f'disturbance/wrench stamped {stamp} ns, more than '
                         f'{window_s:g} s from the plant\'s {current_ns} ns', 'out_of_window')
    magnitude = math.sqrt(force[0] ** 2 + force[1] ** 2 + force[2] ** 2)
    if magnitude > max_n:
        raise BadMessage(f'disturbance/wrench of {magnitude:.6g} N exceeds '
                         f'machine.external_force_max_n = {max_n:g} N', 'too_large')
    return force
