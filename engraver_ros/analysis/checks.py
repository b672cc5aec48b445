"""The nodes' input checks, applied offline: which recorded messages the graph would drop.

A message that fails a check is skipped by the analysis and counted per topic and reason
(:class:`Rejections`), never used and never silently lost. The checks mirror the nodes'
(``read_joint_values`` in :mod:`engraver_ros.contract`, ``read_tip_reference`` in
:mod:`engraver_ros.nodes.messages`, ``StampGate`` in :mod:`engraver_ros.nodes.stamps`),
without importing rclpy:

- content (:func:`decode`): ``bad_length`` (a wrong count of joints, values, points or
  transforms), ``bad_names`` (joint names other than gantry_x, gantry_y, rod_1..3 in
  any order (a bag from before the 5-DOF machine: rod_1..3), or than tool_tip),
  ``non_finite`` (a NaN or infinite value in any field read, or a rotation that is not a
  unit quaternion with the tool axis up);
- stamps (:func:`screen_stamps`): ``off_grid`` (not k / rate_hz in whole ns; checked only
  when the bag's custom_data has rate_hz), ``out_of_window`` (a jump of more than
  :data:`STAMP_WINDOW_S` past the newest accepted stamp that the stream then comes back
  below: a lone far-future stamp, while a real gap is kept), ``duplicate_stamp`` and
  ``old_stamp`` (a stamp already accepted, or older than the newest accepted one, in bag
  order; not applied to commands, which :mod:`.commands` sorts out against the states);
- ``undecodable``: bytes rosbags cannot deserialize (counted by the reader).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..contract import JOINT_NAMES, NS_PER_S, ROD_NAMES, TIP_JOINT, stamp_ns
from ..core.machine_kinematics import tilts_of_quaternion

__all__ = ['HEAD_JOINT_NAMES', 'REJECT_REASONS', 'STAMP_WINDOW_S', 'Rejected',
           'Rejections', 'Sample', 'decode', 'on_grid', 'screen_stamps']


#: The joints of a bag from before the 5-DOF machine (the head alone: the gantry did not
#: exist, which is the clamped gantry at home, so its joints read 0).
HEAD_JOINT_NAMES = ROD_NAMES
#: Largest jump of sim time past the newest accepted stamp (the nodes' default
#: ``stamp_window_s``) [s].
STAMP_WINDOW_S = 1.0
#: Every reason a message is rejected for, in report order.
REJECT_REASONS = ('undecodable', 'bad_length', 'bad_names', 'non_finite', 'off_grid',
                  'out_of_window', 'duplicate_stamp', 'old_stamp')

Vec = tuple[float, ...]


class Rejected(ValueError):
    """A recorded message the graph's nodes would have dropped.

    Attributes:
        reason: One of :data:`REJECT_REASONS`.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass
class Rejections:
    """Rejected messages: topic -> reason -> count, and the first message of each."""

    counts: dict[str, dict[str, int]] = field(default_factory=dict)
    examples: dict[str, dict[str, str]] = field(default_factory=dict)
    """topic -> reason -> the first rejection's text (stamp and why)."""

    def add(self, topic: str, reason: str, text: str) -> None:
        """Count one rejected message of ``topic``."""
        per_topic = self.counts.setdefault(topic, {})
        per_topic[reason] = per_topic.get(reason, 0) + 1
        self.examples.setdefault(topic, {}).setdefault(reason, text)

    @property
    def total(self) -> int:
        """Rejected messages over every topic."""
        return sum(sum(r.values()) for r in self.counts.values())


@dataclass(frozen=True)
class Sample:
    """One accepted message's values: stamp [ns], two value groups, position in the bag."""

    stamp: int
    first: Vec
    second: Vec = ()
    index: int = 0
    """Order of the message in its topic, as recorded."""


def _finite(values: Sequence[float], what: str) -> Vec:
    out = tuple(map(float, values))
    if not all(map(math.isfinite, out)):
        raise Rejected('non_finite', f'{what}: non-finite value in {list(out)}')
    return out


def joint_values(names: Sequence[str], values: Any, what: str) -> Vec:
    """The five joints' values of one field, in :data:`JOINT_NAMES` order (as
    ``read_joint_values``); a message of the head alone (rod_1..3, a bag from before the
    5-DOF machine) gives its gantry as 0 (it was clamped at home).

    Raises:
        Rejected: wrong joint count (bad_length), names (bad_names), or a NaN/inf.
    """
    vals = values.tolist() if isinstance(values, np.ndarray) else list(values)
    names = list(names)
    expected = HEAD_JOINT_NAMES if len(names) == len(HEAD_JOINT_NAMES) else JOINT_NAMES
    if len(vals) != len(expected):
        raise Rejected('bad_length', f'{what}: {len(vals)} values, expected '
                                     f'{len(expected)}')
    if names != list(expected):
        if sorted(names) != sorted(expected):
            raise Rejected('bad_names', f'{what}: joint names {names} are not '
                                        f'{list(JOINT_NAMES)}')
        vals = [vals[names.index(n)] for n in expected]
    out = _finite(vals, what)
    return out if expected is JOINT_NAMES else (0.0, 0.0, *out)


def _xyz(v: Any) -> Vec:
    return (float(v.x), float(v.y), float(v.z))


def _point(msg: Any) -> Sample:
    """A tip/state: the tip [m]; a PoseStamped's tool tilts (alpha, beta) [rad] in
    ``second`` (a PointStamped, from before the 5-DOF machine, has none)."""
    pose = getattr(msg, 'pose', None)
    if pose is None:
        return Sample(stamp_ns(msg.header.stamp), _finite(_xyz(msg.point), 'point'))
    o = pose.orientation
    quat = _finite((o.x, o.y, o.z, o.w), 'orientation')
    try:
        tilts = tilts_of_quaternion(*quat)
    except ValueError as err:
        raise Rejected('non_finite', f'orientation: {err}') from err
    return Sample(stamp_ns(msg.header.stamp), _finite(_xyz(pose.position), 'position'), tilts)


def _wrench(msg: Any) -> Sample:
    force = _finite(_xyz(msg.wrench.force), 'force')
    return Sample(stamp_ns(msg.header.stamp), force, _finite(_xyz(msg.wrench.torque), 'torque'))


def _joint_state(msg: Any) -> Sample:
    """Rod lengths and efforts; the rates are checked as the controller reads them."""
    names = msg.name
    position = joint_values(names, msg.position, 'position')
    joint_values(names, msg.velocity, 'velocity')
    return Sample(stamp_ns(msg.header.stamp), position, joint_values(names, msg.effort, 'effort'))


def _command(msg: Any) -> Sample:
    """A rod force command: its efforts only (the plant reads nothing else)."""
    return Sample(stamp_ns(msg.header.stamp), (), joint_values(msg.name, msg.effort, 'effort'))


def _reference(msg: Any) -> Sample:
    """A tip reference (as ``read_tip_reference``): one tool_tip point, all finite."""
    if list(msg.joint_names) != [TIP_JOINT]:
        raise Rejected('bad_names', f'joint names {list(msg.joint_names)} are not '
                                    f'[{TIP_JOINT!r}]')
    if len(msg.points) != 1:
        raise Rejected('bad_length', f'{len(msg.points)} points, expected 1')
    point = msg.points[0]
    if len(point.transforms) != 1 or len(point.velocities) != 1 \
            or len(point.accelerations) != 1:
        raise Rejected('bad_length', 'the point needs one transform, velocity and '
                                     'acceleration')
    pos = _finite(_xyz(point.transforms[0].translation), 'position')
    _finite((*_xyz(point.velocities[0].linear), *_xyz(point.accelerations[0].linear)),
            'velocity or acceleration')
    r = point.transforms[0].rotation
    quat = _finite((r.x, r.y, r.z, r.w), 'rotation')
    try:  # the tool's tilts (identity: a vertical tool in tcp, the free tilts of head_only)
        tilts = tilts_of_quaternion(*quat)
    except ValueError as err:
        raise Rejected('non_finite', f'rotation: {err}') from err
    return Sample(stamp_ns(msg.header.stamp), pos, tilts)


#: The checks and values of each data topic the analysis reads.
_DECODERS: dict[str, Callable[[Any], Sample]] = {
    '/tip/reference': _reference,
    '/tip/state': _point,
    '/rod_forces/command': _command,
    '/joint_states': _joint_state,
    '/disturbance/applied': _wrench,
    '/cutting/force': _wrench,
}


def decode(topic: str, msg: Any, index: int) -> Sample:
    """Check one deserialized message of a data topic and take its values.

    Args:
        topic: The topic (a key of the run's topics, leading slash).
        msg: The message, as rosbags deserializes it.
        index: Its order in the topic.

    Raises:
        Rejected: the message fails a content check.
    """
    try:
        sample = _DECODERS[topic](msg)
    except (AttributeError, IndexError, TypeError) as err:  # a field missing or malformed
        raise Rejected('bad_length', f'malformed: {err}') from err
    return Sample(sample.stamp, sample.first, sample.second, index)


def on_grid(stamp: int, rate_hz: float) -> bool:
    """Whether ``stamp`` [ns] is a step's stamp k / rate_hz exactly (as the nodes round)."""
    return stamp >= 0 and round(round(stamp * rate_hz / NS_PER_S) * NS_PER_S / rate_hz) == stamp


def screen_stamps(topic: str, samples: list[Sample], rate_hz: float | None,
                  rejections: Rejections, *, order: bool = True) -> list[Sample]:
    """The samples whose stamps a node would accept, in bag order; the others counted.

    Args:
        topic: The topic (for the counts).
        samples: The topic's samples that passed the content checks, in bag order.
        rate_hz: The step rate [Hz]; None: the grid is not checked.
        rejections: Where the rejected samples are counted.
        order: Also reject duplicate and out-of-order stamps.
    """
    window = round(STAMP_WINDOW_S * NS_PER_S)
    kept_grid = []
    for s in samples:
        if rate_hz is not None and not on_grid(s.stamp, rate_hz):
            rejections.add(topic, 'off_grid', f'stamp {s.stamp} ns is not on the '
                                              f'{rate_hz:g} Hz step grid')
        else:
            kept_grid.append(s)
    # the smallest stamp after each sample: does the stream come back below a jump?
    later_min = [0] * len(kept_grid)
    low = math.inf
    for i in range(len(kept_grid) - 1, -1, -1):
        later_min[i] = int(low) if low != math.inf else -1
        low = min(low, kept_grid[i].stamp)
    accepted: list[Sample] = []
    seen: set[int] = set()
    newest = -1
    for i, s in enumerate(kept_grid):
        back = later_min[i]
        if (newest < 0 or s.stamp > newest + window) and 0 <= back < s.stamp - window:
            rejections.add(topic, 'out_of_window',
                           f'stamp {s.stamp} ns jumps more than {STAMP_WINDOW_S:g} s past '
                           f'{max(newest, 0)} ns and the stream comes back to {back} ns')
            continue
        if order and s.stamp in seen:
            rejections.add(topic, 'duplicate_stamp', f'stamp {s.stamp} ns again')
            continue
        if order and s.stamp < newest:
            rejections.add(topic, 'old_stamp', f'stamp {s.stamp} ns after {newest} ns')
            continue
        seen.add(s.stamp)
        newest = max(newest, s.stamp)
        accepted.append(s)
    return accepted
