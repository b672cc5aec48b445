"""trajectory_generator: publishes the scenario's tool-tip reference ahead of sim time."""

from __future__ import annotations

import sys
import time
from typing import Any

from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core import Kinematics, Trajectory, make_trajectory
from .common import (
    READER_QOS,
    REFERENCE_QOS,
    BadMessage,
    Diagnostics,
    StampGate,
    control_qos,
    declare,
    declare_machine,
    declare_rate_and_mode,
    declare_stamp_window,
    declare_typed_section,
    run_node,
    stamp_ns,
    step_of,
    step_stamp,
    subscribe_decoded,
)
from .messages import tip_reference_msg

__all__ = ['TRAJECTORY_PARAMETERS', 'TrajectoryGenerator', 'declare_trajectory', 'main']

#: scenario.trajectory.* parameters: name -> (default, description). Defaults as the core's.
TRAJECTORY_PARAMETERS: dict[str, tuple[Any, str]] = {
    'type': ('circle', 'trajectory type: circle, line or hold'),
    'radius_m': (0.1, 'circle radius [m]'),
    'period_s': (7.0, 'circle period T [s]'),
    'center_m': ([0.0, 0.0, -0.5], 'circle centre in base_link [m]'),
    'phase_rad': (0.0, 'circle phase at t = 0 [rad] (0 starts at centre + (0, r, 0))'),
    'start_m': ([0.0, 0.0, -0.5], 'line start in base_link [m]'),
    'end_m': ([0.1, 0.0, -0.5], 'line end in base_link [m]'),
    'feed_m_s': (0.02, 'line feed [m/s]'),
    'accel_m_s2': (0.0, 'line feed ramp [m/s^2] (0: the feed steps)'),
    'start_time_s': (0.0, 'line start time [s]'),
    'point_m': ([0.0, 0.0, -0.5], 'hold point in base_link [m]'),
    'ramp_s': (0.0, 'blend in from the home tip over this time [s] (0: no blend)'),
}

_ARGS = {'circle': ('radius_m', 'period_s', 'center_m', 'phase_rad'),
         'line': ('start_m', 'end_m', 'feed_m_s', 'accel_m_s2', 'start_time_s'),
         'hold': ('point_m',)}


def declare_trajectory(node: Node, start_m: Any) -> Trajectory:
    """Declare ``scenario.trajectory.*`` (read-only) and build the trajectory.

    Args:
        start_m: the machine's tip at t = 0 [m] (for ``ramp_s``).

    Raises:
        ValueError: the values do not make a trajectory (the message names the argument).
    """
    spec = declare_typed_section(node, 'scenario.trajectory', TRAJECTORY_PARAMETERS, _ARGS,
                                 extra=('ramp_s',))
    return make_trajectory(spec, start_m=start_m)


class TrajectoryGenerator(Node):
    """Samples the trajectory at every step k, ``lead_steps`` ahead of the plant.

    lockstep: follows /clock (sim time): every /clock keeps ``lead_steps`` references
    ahead of it. realtime: the first live /clock ties sim time to wall time; from then on
    a wall timer (``batch_period_s``) publishes up to ``lead_steps`` ahead of the sim time
    the wall clock implies, and /clock is no longer read.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('trajectory_generator', **kwargs)
        self.rate_hz, self.mode = declare_rate_and_mode(self)
        machine = declare_machine(self)
        self.lead_steps = int(declare(self, 'lead_steps', 200, 'steps published ahead of /clock',
                                      read_only=True, low=1, high=100000))
        self.duration_s = float(declare(self, 'scenario.duration_s', 0.0,
                                        'run length [s]; references stop after it (0: never)',
                                        read_only=True, low=0.0))
        self.batch_period_s = float(declare(
            self, 'batch_period_s', 0.01, 'realtime: wall period of the reference batches [s]',
            read_only=True, low=1e-4, high=1.0))
        declare(self, 'scenario.name', 'unnamed', 'scenario name', read_only=True)
        kin = Kinematics(machine)
        self.trajectory = declare_trajectory(self, kin.pose_to_tip(kin.home_pose()))
        self.last_step = (round(self.duration_s * self.rate_hz) if self.duration_s > 0
                          else None)

        self.publisher = self.create_publisher(MultiDOFJointTrajectory, 'tip/reference',
                                               REFERENCE_QOS)
        self.diagnostics = Diagnostics(self)
        # realtime: only the first live /clock matters (volatile: no old samples)
        self.clock_sub = subscribe_decoded(
            self, '/clock', self.on_clock,
            READER_QOS if self.mode == 'lockstep' else control_qos(self.mode),
            self.diagnostics.drop)
        self.clock_gate = StampGate('/clock', self.rate_hz, declare_stamp_window(self))
        self.wall_origin: tuple[float, int] | None = None  # (wall time [s], sim step) pair
        self._msg: MultiDOFJointTrajectory | None = None  # made once, then filled in place
        self.next_step = 0
        self.publish_until(self.lead_steps)
        self.diagnostics.set('OK', f'{self.trajectory.kind} reference, {self.lead_steps} '
                             'steps ahead')

    def publish_until(self, step: int) -> None:
        """Publish the references of every step up to ``step`` not yet published."""
        if self.last_step is not None:
            step = min(step, self.last_step)
        while self.next_step <= step:
            stamp = step_stamp(self.next_step, self.rate_hz)
            sample = self.trajectory.sample(self.next_step / self.rate_hz)
            self._msg = tip_reference_msg(stamp, sample, msg=self._msg)
            self.publisher.publish(self._msg)
            self.next_step += 1
        self.diagnostics.values['published'] = str(self.next_step)

    def on_clock(self, msg: Any) -> None:
        """Keep ``lead_steps`` references ahead of sim time (realtime: the first /clock)."""
        stamp = stamp_ns(msg.clock)
        try:  # a stray /clock (another writer, a far-future stamp) must not move time
            self.clock_gate.check(stamp)
        except BadMessage as err:
            self.diagnostics.drop('clock', err)
            return
        self.clock_gate.accept(stamp)
        self.diagnostics.stamp = stamp
        step = step_of(stamp, self.rate_hz)
        if self.mode == 'realtime':
            if self.wall_origin is None:
                self.wall_origin = (time.monotonic(), step)
                self.create_timer(self.batch_period_s, self.on_batch)
            return
        # refill in batches of half the lead: the readers (inverse kinematics, controller,
        # sensors, recorder) then wake once per batch instead of once per step
        if self.next_step - step <= self.lead_steps // 2 + 1:
            self.publish_until(step + self.lead_steps)

    def on_batch(self) -> None:
        """Realtime: publish up to ``lead_steps`` ahead of the sim time of the wall clock."""
        assert self.wall_origin is not None
        if self.clock_sub is not None:  # not from within its own callback
            self.destroy_subscription(self.clock_sub)
            self.clock_sub = None
        wall0, step0 = self.wall_origin
        now_step = step0 + int((time.monotonic() - wall0) * self.rate_hz)
        self.diagnostics.stamp = step_stamp(now_step, self.rate_hz)
        self.publish_until(now_step + self.lead_steps)


def main(args: list[str] | None = None) -> int:
    """Run the node (``ros2 run engraver_ros trajectory_generator``)."""
    return run_node(TrajectoryGenerator, args)


if __name__ == '__main__':
    sys.exit(main())
