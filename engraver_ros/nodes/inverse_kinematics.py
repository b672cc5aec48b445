"""inverse_kinematics: tip/reference -> joint_reference; unreachable references never pass."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from ..contract import JOINT_NAMES, BadMessage
from ..core import Kinematics, WorkspaceError
from ..core.kernel import Vec
from ..core.machine_kinematics import MachineKinematics
from .codec import joint_trajectory_codec
from .diagnostics import Diagnostics
from .messages import ToolTilts, read_tool_reference, tool_tilts
from .parameters import declare, declare_machine, declare_rate_and_mode, declare_stamp_window
from .qos import READER_QOS, REFERENCE_QOS
from .readers import ReadersGate
from .runner import WithHooks, run_node
from .stamps import StampGate
from .topics import subscribe_decoded

__all__ = ['InverseKinematics', 'main']

#: What to do with an unreachable tip reference.
UNREACHABLE_POLICIES = ('reject', 'clamp')

#: A tool pose to hold: tip in world [m] and the tilts (alpha, beta) [rad] (None: head_only).
Held = tuple[Vec, tuple[float, float] | None]

_ZERO5 = (0.0, 0.0, 0.0, 0.0, 0.0)


class InverseKinematics(Node, WithHooks):
    """Maps each tool reference to the five joints' positions, rates and accelerations.

    ``machine.kinematics`` head_only (the paper): the gantry stays at home (joints 0), the
    head follows the tip in closed form (the tool's tilts follow from it; a reference with
    a rotation is refused). tcp: the head takes Z and the reference's tilts, the gantry the
    rest of X and Y (:class:`MachineKinematics`).

    An unreachable reference (outside the head's workspace or the gantry's travel) is not
    passed on: ``unreachable: reject`` holds the last reachable joint reference at rest for
    that stamp; ``clamp`` holds the reachable tool pose nearest to the request on the
    segment from the last reachable one. Either way the stamp is answered and the event is
    counted on /diagnostics (bringup warns, and exits non-zero under ``reject``). A
    malformed reference is dropped and counted; nothing is published for it.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('inverse_kinematics', **kwargs)
        self.rate_hz, self.mode = declare_rate_and_mode(self)
        machine = declare_machine(self)
        self.kinematics_mode = machine.kinematics
        self.kinematics = Kinematics(machine)
        self.machine_kinematics = MachineKinematics(machine, machine.kinematics)
        self.policy = declare(self, 'unreachable', 'reject',
                              'unreachable tip reference: reject (hold the last reachable) '
                              'or clamp (nearest reachable point toward it)',
                              read_only=True, choices=UNREACHABLE_POLICIES)
        self.wait_for_readers = int(declare(
            self, 'wait_for_readers', 1, 'joint_reference readers matched before the first '
            'joint reference goes out (until then they are kept, in order): a volatile '
            'reader, as rclpy\'s default QoS makes, never gets what went out before it '
            'matched', read_only=True, low=0, high=100))
        self.publisher = self.create_publisher(JointTrajectory, 'joint_reference', REFERENCE_QOS)
        self.diagnostics = Diagnostics(self)
        subscribe_decoded(self, 'tip/reference', self.on_reference, READER_QOS,
                          self.diagnostics.drop)
        kin = self.kinematics
        home_tip: Vec = tuple(kin.pose_to_tip(kin.home_pose()).tolist())
        self.last: Held = (home_tip, None if self.kinematics_mode == 'head_only'
                           else (0.0, 0.0))
        self._codec = joint_trajectory_codec(JOINT_NAMES)  # packed as CDR bytes a step
        self.gate = StampGate('tip/reference', self.rate_hz, declare_stamp_window(self))
        #: references converted before the readers matched: (stamp, motion), in order
        self.held: list[tuple[int, tuple[Any, Any, Any]]] | None = []
        for key in (f'{self.policy}ed_unreachable', 'converted'):
            self.diagnostics.count(key, 0)
        self.diagnostics.values['kinematics'] = self.kinematics_mode
        self.diagnostics.set('OK', f'waiting for tip/reference and {self.wait_for_readers} '
                             f'joint_reference reader(s) (unreachable: {self.policy}, '
                             f'kinematics {self.kinematics_mode})')
        self.start_gate = ReadersGate(self, [(self.publisher, self.wait_for_readers)],
                                      self.start)

    def start(self) -> None:
        """Publish what was kept (once the readers have matched)."""
        held, self.held = self.held or [], None
        for stamp, motion in held:
            self._publish(stamp, motion)
        self.diagnostics.set('OK', f'converting tip/reference (unreachable: {self.policy}, '
                             f'kinematics {self.kinematics_mode}); '
                             f'{self.publisher.get_subscription_count()} reader(s)')

    def _publish(self, stamp: int, motion: tuple[Any, Any, Any]) -> None:
        pos, vel, acc = motion
        self.publisher.publish(self._codec.encode(stamp, [*pos, *vel, *acc]))

    def send(self, stamp: int, motion: tuple[Any, Any, Any]) -> None:
        """Publish a joint reference, or keep it until the readers are there."""
        if self.held is None:
            self._publish(stamp, motion)
        else:
            pos, vel, acc = (tuple(float(v) for v in m) for m in motion)
            self.held.append((stamp, (pos, vel, acc)))

    def on_reference(self, msg: Any) -> None:
        """Convert one reference; unreachable ones are replaced as ``unreachable`` says.

        A malformed reference (bad layout, a non-finite value, a rotation the mode does
        not take) or one whose stamp the gate refuses (off the grid, not after the last,
        beyond ``stamp_window_s``) is dropped and counted, and changes nothing: the
        content is checked before the stamp is recorded, so a bad message cannot move this
        node's notion of time.
        """
        try:
            stamp, pos, vel, acc, part = read_tool_reference(msg)
            tilts = tool_tilts(part, self.kinematics_mode)
            self.gate.check(stamp)
        except BadMessage as err:
            self.diagnostics.drop('bad_reference', err)
            return
        self.gate.accept(stamp)
        self.diagnostics.stamp = stamp
        try:
            motion = self.joint_motion(pos, vel, acc, tilts)
        except WorkspaceError as err:
            self.diagnostics.count(f'{self.policy}ed_unreachable')
            self.diagnostics.set('WARN', f'unreachable tip reference at t = {stamp * 1e-9:.4f} '
                                 f's ({err}): {self.policy}', throttle=True)
            wanted: Held = (pos, None if tilts is None else (tilts[0], tilts[1]))
            target = self.clamp(wanted) if self.policy == 'clamp' else self.last
            self.publish_hold(stamp, target)
            return
        self.last = (pos, None if tilts is None else (tilts[0], tilts[1]))
        self.send(stamp, motion)
        self.diagnostics.count('converted')
        if self.diagnostics.level != 'OK':
            self.diagnostics.set('OK', 'reference reachable again')

    def joint_motion(self, pos: Vec, vel: Vec, acc: Vec, tilts: ToolTilts | None
                     ) -> tuple[Any, Any, Any]:
        """Joint positions, rates, accelerations (five each) of a tool reference.

        Raises:
            WorkspaceError: the reference is unreachable.
        """
        if tilts is None:  # head_only: the head's closed form, the gantry at home
            lengths, rates, accs = self.kinematics.rod_motion_from_tip_values(pos, vel, acc)
            return ((0.0, 0.0, *lengths), (0.0, 0.0, *rates), (0.0, 0.0, *accs))
        q, qd, qdd = self.machine_kinematics.joint_motion_of_tool(
            pos, vel, acc, tilts[0], tilts[1], tilts[2:4], tilts[4:6])
        return q.tolist(), qd.tolist(), qdd.tolist()

    def joints(self, held: Held) -> list[float]:
        """The five joints [m] of a tool pose at rest.

        Raises:
            WorkspaceError: the pose is unreachable.
        """
        tip, tilts = held
        if tilts is None:
            lengths = self.kinematics.rod_lengths(self.kinematics.tip_to_pose(tip))
            return [0.0, 0.0, *(float(v) for v in lengths)]
        return self.machine_kinematics.joints_of_tool(tip, tilts[0], tilts[1]).tolist()

    def clamp(self, wanted: Held) -> Held:
        """The reachable tool pose nearest ``wanted`` on the segment from the last reachable
        one (tip and tilts interpolated together), by bisection."""
        (tip0, tilt0), (tip1, tilt1) = self.last, wanted
        inside, outside = 0.0, 1.0

        def at(u: float) -> Held:
            tip = tuple((np.array(tip0) + u * (np.array(tip1) - np.array(tip0))).tolist())
            if tilt0 is None or tilt1 is None:
                return tip, None
            return tip, (tilt0[0] + u * (tilt1[0] - tilt0[0]),
                         tilt0[1] + u * (tilt1[1] - tilt0[1]))

        for _ in range(30):
            mid = 0.5 * (inside + outside)
            try:
                self.joints(at(mid))
            except WorkspaceError:
                outside = mid
            else:
                inside = mid
        return at(inside)

    def publish_hold(self, stamp: int, held: Held) -> None:
        """Publish the joints of a reachable tool pose at rest, stamped ``stamp``."""
        q = self.joints(held)
        self.last = held
        self.send(stamp, (q, _ZERO5, _ZERO5))


def main(args: list[str] | None = None) -> int:
    """Run the node (``ros2 run engraver_ros inverse_kinematics``)."""
    return run_node(InverseKinematics, args)


if __name__ == '__main__':
    sys.exit(main())
