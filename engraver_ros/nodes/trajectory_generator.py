"""trajectory_generator: publishes the scenario's tool-tip reference ahead of sim time."""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..contract import TIP_JOINT, BadMessage, stamp_ns, step_of, step_stamp
from ..core import Kinematics, MachineParams, TipSample, Trajectory, make_trajectory
from ..nc.planner import FEED_SCALE_RANGE
from ..nc.run import (
    DEFAULT_SETTLE_S,
    DEFAULT_WORK_OFFSET_M,
    PROGRAM_KEYS,
    ProgramRun,
    load_program_run,
)
from .codec import tip_reference_codec
from .diagnostics import Diagnostics
from .messages import WORLD_FRAME, nc_status_cdr, nc_status_msg, tip_reference_values
from .parameters import (
    declare,
    declare_machine,
    declare_rate_and_mode,
    declare_stamp_window,
    declare_typed_section,
)
from .qos import LIVE_DATA_QOS, READER_QOS, REFERENCE_QOS, control_qos
from .readers import ReadersGate
from .runner import WithHooks, run_node
from .stamps import StampGate
from .topics import subscribe_decoded

__all__ = ['TRAJECTORY_PARAMETERS', 'TrajectoryGenerator', 'declare_trajectory',
           'declare_trajectory_spec', 'main']

#: scenario.trajectory.* parameters: name -> (default, description). Defaults as the core's.
TRAJECTORY_PARAMETERS: dict[str, tuple[Any, str]] = {
    'type': ('circle', 'trajectory type: circle, line, hold or program'),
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
    'file': ('', 'program: the part program (a path, or a name in config/programs)'),
    'work_offset_m': (list(DEFAULT_WORK_OFFSET_M),
                      'program: G54 work offset, program zero in base_link [m]'),
    'settle_s': (DEFAULT_SETTLE_S, 'program: the run goes on this long after the motion [s]'),
}

_ARGS = {'circle': ('radius_m', 'period_s', 'center_m', 'phase_rad'),
         'line': ('start_m', 'end_m', 'feed_m_s', 'accel_m_s2', 'start_time_s'),
         'hold': ('point_m',),
         'program': PROGRAM_KEYS}


def declare_trajectory_spec(node: Node) -> dict[str, Any]:
    """Declare ``scenario.trajectory.*`` (read-only) and return the type's arguments."""
    return declare_typed_section(node, 'scenario.trajectory', TRAJECTORY_PARAMETERS, _ARGS,
                                 extra=('ramp_s',))


def declare_trajectory(node: Node, machine: MachineParams, rate_hz: float
                       ) -> Trajectory | ProgramRun:
    """Declare ``scenario.trajectory.*`` (read-only) and build the trajectory.

    ``type: program`` reads, interprets and plans the part program (a ProgramRun); the
    other types are the core's trajectories (``ramp_s`` blends in from the home tip).

    Raises:
        ValueError: the values do not make a trajectory (the message names the argument),
            or the program is wrong (ProgramError, PlanError: its file and line).
    """
    spec = declare_trajectory_spec(node)
    if spec['type'] == 'program':
        if spec.pop('ramp_s'):
            raise ValueError('scenario.trajectory.ramp_s: a program starts from the home '
                             'tip itself (its first move); ramp_s must be 0')
        return load_program_run(spec, machine, rate_hz, mode=machine.kinematics)
    kin = Kinematics(machine)
    return make_trajectory(spec, start_m=kin.pose_to_tip(kin.home_pose()))


class TrajectoryGenerator(Node, WithHooks):
    """Samples the trajectory at every step k, ``lead_steps`` ahead of the plant.

    lockstep: follows /clock (sim time): every /clock keeps ``lead_steps`` references
    ahead of it. realtime: the first live /clock ties sim time to wall time; from then on
    a wall timer (``batch_period_s``) publishes up to ``lead_steps`` ahead of the sim time
    the wall clock implies, and /clock is no longer read.
    """

    def __init__(self, **kwargs: Any) -> None:
        """Declare the trajectory or program, its writers, its /clock reader and timers.

        Longer than a function should be, by design: the node's whole set-up in the
        ros2/examples order (parameters with their descriptors, publishers and
        subscriptions, timers), each parameter declared beside what reads it.
        """
        super().__init__('trajectory_generator', **kwargs)
        self.rate_hz, self.mode = declare_rate_and_mode(self)
        machine = declare_machine(self)
        self.lead_steps = int(declare(self, 'lead_steps', 200, 'steps published ahead of /clock',
                                      read_only=True, low=1, high=100000))
        self.duration_s = float(declare(self, 'scenario.duration_s', 0.0,
                                        'run length [s]; references stop after it (0: never)',
                                        read_only=True, low=0.0))
        self.wait_for_readers = int(declare(
            self, 'wait_for_readers', 1, 'tip/reference readers matched before the first '
            'reference goes out (one that matches later depends on the writer\'s history, '
            'which Fast DDS does not always deliver to a late joiner: eProsima/Fast-DDS#3822)',
            read_only=True, low=0, high=100))
        self.wait_for_status_readers = int(declare(
            self, 'wait_for_status_readers', 1, 'with a program: nc/status readers matched '
            'before the first reference goes out (nc/status is volatile: a reader that comes '
            'later gets the current status; bringup: 2, the plant and the recorder)',
            read_only=True, low=0, high=100))
        self.batch_period_s = float(declare(
            self, 'batch_period_s', 0.01, 'realtime: wall period of the reference batches [s]',
            read_only=True, low=1e-4, high=1.0))
        declare(self, 'scenario.name', 'unnamed', 'scenario name', read_only=True)
        made = declare_trajectory(self, machine, self.rate_hz)
        #: tcp with a program: the references carry the program's tilts (tool_sample)
        self.tilted = machine.kinematics == 'tcp' and isinstance(made, ProgramRun)
        self.program: ProgramRun | None = made if isinstance(made, ProgramRun) else None
        self.trajectory: Trajectory = made.path if isinstance(made, ProgramRun) else made
        # a program's run (0 s in the scenario) ends with the program: a feed override or
        # hold moves its end, and every nc/status says where it is (the plant follows)
        self.follows_program = self.program is not None and self.duration_s == 0.0
        self.last_step = round(self.duration_s * self.rate_hz) if self.duration_s > 0 \
            else None
        self.feed_override = float(declare(
            self, 'feed_override', 1.0, 'program: feed override [-] (0.1 to 2.0), applied '
            'from the next unpublished reference on', low=FEED_SCALE_RANGE[0],
            high=FEED_SCALE_RANGE[1]))
        self.feed_hold = bool(declare(
            self, 'feed_hold', False, 'program: true stops the motion (feed hold) within '
            'the limits from the next unpublished reference on; false resumes'))
        if self.program is None and (self.feed_override != 1.0 or self.feed_hold):
            raise ValueError('feed_override and feed_hold need a program trajectory '
                             f'(scenario.trajectory.type: program); this one is '
                             f'{self.trajectory.kind}')
        if self.program is not None and self.feed_override != 1.0:
            self.program.path.set_feed_scale(0.0, self.feed_override)
        if self.program is not None and self.feed_hold:
            self.program.path.hold(0.0)
        self._update_end()

        self.publisher = self.create_publisher(MultiDOFJointTrajectory, 'tip/reference',
                                               REFERENCE_QOS)
        self.status_publisher = self.create_publisher(DiagnosticArray, 'nc/status',
                                                      LIVE_DATA_QOS)
        self._status_key: tuple[Any, ...] | None = None
        self._status_stamp = -1
        self.diagnostics = Diagnostics(self)
        # realtime: only the first live /clock matters (volatile: no old samples)
        self.clock_sub = subscribe_decoded(
            self, '/clock', self.on_clock,
            READER_QOS if self.mode == 'lockstep' else control_qos(self.mode),
            self.diagnostics.drop)
        window_s = declare_stamp_window(self)
        self.clock_gate = StampGate('/clock', self.rate_hz, window_s)
        if self.program is not None and self.lead_steps > window_s * self.rate_hz:
            # the plant takes an nc/status at most stamp_window_s after the one before
            raise ValueError(f'lead_steps ({self.lead_steps}) must be at most stamp_window_s '
                             f'x rate_hz ({window_s:g} s x {self.rate_hz:g} Hz) with a program: '
                             'nc/status comes once per batch of references')
        self.wall_origin: tuple[float, int] | None = None  # (wall time [s], sim step) pair
        self._codec = tip_reference_codec(WORLD_FRAME, TIP_JOINT)  # packed as CDR bytes
        self.next_step = 0
        # run-time parameters (feed_override, feed_hold): once every parameter is declared
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)
        #: sim step of the newest accepted /clock (the first batch starts from it)
        self.clock_step = 0
        self.started = False
        self.diagnostics.set('OK', f'waiting for {self.wait_for_readers} tip/reference '
                             'reader(s)')
        writers = [(self.publisher, self.wait_for_readers)]
        if self.program is not None:
            writers.append((self.status_publisher, self.wait_for_status_readers))
        self.start_gate = ReadersGate(self, writers, self.start)

    def start(self) -> None:
        """Publish the first batch (once the readers have matched)."""
        self.started = True
        self.publish_until(self.clock_step + self.lead_steps)
        self.diagnostics.set('OK', f'{self.trajectory.kind} reference, {self.lead_steps} '
                             'steps ahead')
        self.diagnostics.publish()  # at once: bringup starts the plant on it

    def _update_end(self) -> None:
        """A program run's last step: the program's end now (None while held)."""
        if self.follows_program:
            assert self.program is not None
            end = self.program.end_s
            self.last_step = round(end * self.rate_hz) if math.isfinite(end) else None

    def publish_until(self, step: int) -> None:
        """Publish the references of every step up to ``step`` not yet published.

        With a program, nc/status goes out when the line, state, feed scale or end changes,
        and once more for the last step published (so the plant knows the end up to it).
        """
        if self.last_step is not None:
            step = min(step, self.last_step)
        published = False
        while self.next_step <= step:
            stamp = step_stamp(self.next_step, self.rate_hz)
            t = self.next_step / self.rate_hz
            if self.program is not None:
                self._publish_status(stamp, t)
            if self.tilted:
                assert self.program is not None
                tool = self.program.path.tool_sample(t)
                assert tool.alpha is not None and tool.beta is not None
                rates, accs = tool.tilt_rates, tool.tilt_accelerations
                values = tip_reference_values(
                    TipSample(t, tool.tip, tool.tip_velocity, tool.tip_acceleration),
                    tilts=(tool.alpha, tool.beta, float(rates[0]), float(rates[1]),
                           float(accs[0]), float(accs[1])))
            else:
                values = tip_reference_values(self.trajectory.sample(t))
            self.publisher.publish(self._codec.encode(stamp, values))
            self.next_step += 1
            published = True
        if published and self.program is not None:
            last = self.next_step - 1
            self._publish_status(step_stamp(last, self.rate_hz), last / self.rate_hz,
                                 through=True)
        self.diagnostics.values['published'] = str(self.next_step)

    def _publish_status(self, stamp: int, t: float, through: bool = False) -> None:
        """nc/status on a change of line, state, feed scale or end; ``through``: also
        unchanged, unless this stamp has one already (the batch's last step)."""
        assert self.program is not None
        status = self.program.status(t)
        if self.next_step == self.last_step:
            # the run's last reference: it ends here whether the program has or not
            state = 'finished' if status.state in ('done', 'finished') else 'unfinished'
            status = dataclasses.replace(status, state=state)
            if state == 'unfinished':
                self.diagnostics.set('WARN', f'the run ends at t = {t:.3f} s before the '
                                     f'program: at line {status.line} ({status.state})')
        key = (status.line, status.state, status.feed_scale, self.last_step)
        if (key == self._status_key and not through) or stamp == self._status_stamp:
            return
        self._status_key, self._status_stamp = key, stamp
        program = self.program.program
        self.status_publisher.publish(nc_status_cdr(nc_status_msg(
            stamp, status.line, status.state, status.text, status.feed_scale, program.file,
            program.sha256, self.last_step, program.work_offset_m)))
        self.diagnostics.values['line'] = str(status.line)
        self.diagnostics.values['state'] = status.state

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a feed override or hold without a program (range checks: parameters.declare)."""
        for p in params:
            if p.name in ('feed_override', 'feed_hold') and self.program is None:
                return SetParametersResult(successful=False, reason=(
                    f'{p.name} needs a program trajectory (scenario.trajectory.type: '
                    f'program); this one is {self.trajectory.kind}'))
        return SetParametersResult(successful=True)

    def on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply an accepted override or hold from the next unpublished reference on."""
        if self.program is None:
            return
        t = self.next_step / self.rate_hz
        path = self.program.path
        for p in params:
            if p.name == 'feed_override':
                self.feed_override = float(p.value)
                path.set_feed_scale(t, self.feed_override)
            elif p.name == 'feed_hold':
                self.feed_hold = bool(p.value)
                if self.feed_hold:
                    path.hold(t)
                else:
                    path.resume(t)
        self._update_end()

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
        self.clock_step = step
        if not self.started:
            return  # start() publishes from here on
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
