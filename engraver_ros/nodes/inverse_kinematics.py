"""inverse_kinematics: tip/reference -> joint_reference; unreachable references never pass."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from ..core import Kinematics, RodReference, WorkspaceError
from ..core.kernel import Vec
from .common import (
    READER_QOS,
    REFERENCE_QOS,
    BadMessage,
    Diagnostics,
    StampGate,
    declare,
    declare_machine,
    declare_rate_and_mode,
    declare_stamp_window,
    run_node,
    subscribe_decoded,
)
from .messages import joint_reference_msg, read_tip_reference

__all__ = ['InverseKinematics', 'main']

#: What to do with an unreachable tip reference.
UNREACHABLE_POLICIES = ('reject', 'clamp')


class InverseKinematics(Node):
    """Maps each tip reference to rod lengths, rates and accelerations (closed form).

    An unreachable reference (outside the workspace) is not passed on:
    ``unreachable: reject`` holds the last reachable rod reference at rest for that stamp;
    ``clamp`` holds the reachable point nearest to the request on the segment from the
    last reachable tip. Either way the stamp is answered and the event is counted on
    /diagnostics (bringup warns, and exits non-zero under ``reject``). A malformed
    reference is dropped and counted; nothing is published for it.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('inverse_kinematics', **kwargs)
        self.rate_hz, self.mode = declare_rate_and_mode(self)
        self.kinematics = Kinematics(declare_machine(self))
        self.policy = declare(self, 'unreachable', 'reject',
                              'unreachable tip reference: reject (hold the last reachable) '
                              'or clamp (nearest reachable point toward it)',
                              read_only=True, choices=UNREACHABLE_POLICIES)
        self.publisher = self.create_publisher(JointTrajectory, 'joint_reference', REFERENCE_QOS)
        self.diagnostics = Diagnostics(self)
        subscribe_decoded(self, 'tip/reference', self.on_reference, READER_QOS,
                          self.diagnostics.drop)
        kin = self.kinematics
        self.last_tip: Vec = tuple(kin.pose_to_tip(kin.home_pose()).tolist())
        self._msg = joint_reference_msg(0, RodReference.of(np.zeros(3)))  # filled in place
        self.gate = StampGate('tip/reference', self.rate_hz, declare_stamp_window(self))
        for key in (f'{self.policy}ed_unreachable', 'converted'):
            self.diagnostics.count(key, 0)
        self.diagnostics.set('OK', f'waiting for tip/reference (unreachable: {self.policy})')

    def on_reference(self, msg: Any) -> None:
        """Convert one reference; unreachable ones are replaced as ``unreachable`` says.

        A malformed reference (bad layout, a non-finite value) or one whose stamp the gate
        refuses (off the grid, not after the last, beyond ``stamp_window_s``) is dropped
        and counted, and changes nothing: the content is checked before the stamp is
        recorded, so a bad message cannot move this node's notion of time.
        """
        try:
            stamp, pos, vel, acc = read_tip_reference(msg)
            self.gate.check(stamp)
        except BadMessage as err:
            self.diagnostics.drop('bad_reference', err)
            return
        self.gate.accept(stamp)
        self.diagnostics.stamp = stamp
        try:
            motion = self.kinematics.rod_motion_from_tip_values(pos, vel, acc)
        except WorkspaceError as err:
            self.diagnostics.count(f'{self.policy}ed_unreachable')
            self.diagnostics.set('WARN', f'unreachable tip reference at t = {stamp * 1e-9:.4f} '
                                 f's ({err}): {self.policy}')
            target = self.clamp(pos) if self.policy == 'clamp' else self.last_tip
            self.publish_hold(stamp, target)
            return
        self.last_tip = pos
        self.publisher.publish(joint_reference_msg(stamp, motion, msg=self._msg))
        self.diagnostics.count('converted')
        if self.diagnostics.level != 'OK':
            self.diagnostics.set('OK', 'reference reachable again')

    def clamp(self, tip: Vec) -> Vec:
        """The reachable point nearest ``tip`` on the segment from the last reachable tip."""
        inside, outside = np.array(self.last_tip), np.array(tip)
        for _ in range(30):
            mid = 0.5 * (inside + outside)
            try:
                self.kinematics.tip_to_pose(mid)
            except WorkspaceError:
                outside = mid
            else:
                inside = mid
        return tuple(inside.tolist())

    def publish_hold(self, stamp: int, tip: Vec) -> None:
        """Publish the rod lengths of a reachable ``tip`` at rest, stamped ``stamp``."""
        lengths = self.kinematics.rod_lengths(self.kinematics.tip_to_pose(tip))
        self.last_tip = tip
        zero = (0.0, 0.0, 0.0)
        self.publisher.publish(joint_reference_msg(stamp, (lengths, zero, zero), msg=self._msg))


def main(args: list[str] | None = None) -> int:
    """Run the node (``ros2 run engraver_ros inverse_kinematics``)."""
    return run_node(InverseKinematics, args)


if __name__ == '__main__':
    sys.exit(main())
