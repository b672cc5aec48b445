"""plant_simulator: the machine's dynamics, its disturbance injector, the owner of sim time.

``machine.kinematics`` head_only: the gantry clamped at home, the head's plant (the
paper's, bit for bit); tcp: the coupled gantry and head. joint_states carries the five
joints (gantry_x, gantry_y, rod_1..3) and tip/state the tool's pose (tip and tool axis).
With a workpiece it cuts the stock where the tool is (cutting/force, and the surface on
workpiece/markers at SURFACE_RATE_HZ of sim time; docs/workpiece.md).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ..contract import JOINT_NAMES, BadMessage, read_joint_values, stamp_ns, step_of, step_stamp
from ..core import Kinematics, PlantDivergedError, make_disturbance
from ..core.cutter import CutAlarm, CutRun
from ..core.kernel import Vec
from ..core.machine_kinematics import cut_axis
from ..core.machine_plant import Vec5, make_machine_plant
from ..core.stats import LoopStats
from ..viz.surface import surface_markers
from .codec import JointStateCodec, encode_clock, stamped_codec
from .custom_data import plant_report
from .diagnostics import Diagnostics
from .messages import WORLD_FRAME, pose_values, read_push, wrench_values
from .parameters import declare, declare_machine, declare_rate_and_mode, declare_stamp_window
from .plant_scenario import declare_disturbance_spec, declare_workpiece, program_cut
from .program_status import ProgramLines, read_nc_status
from .qos import DATA_QOS, LIVE_DATA_QOS, LOCKSTEP_QOS, PUSH_QOS, control_qos
from .readers import readers_matched, subscriber_nodes
from .runner import WithHooks, run_node
from .stamps import StampGate, to_time
from .topics import subscribe_decoded
from .trajectory_generator import declare_trajectory_spec

__all__ = ['PlantSimulator', 'main']

#: How often the workpiece's surface is published, in sim time [Hz].
SURFACE_RATE_HZ = 2.0

class PlantSimulator(Node, WithHooks):
    """Integrates the machine (RK4) from the commanded efforts and the disturbance.

    lockstep: publishes /clock = t_k and the state stamped t_k, then integrates to t_k+1
    only with the command stamped t_k, however long it takes: sim time never runs on
    without it. A wait beyond ``late_after_s`` (wall) is reported and counted
    (``late_commands``); beyond ``liveness_timeout_s`` the run ends with an ERROR status
    'failed: ...' naming the step.
    realtime: steps on a wall timer with the latest command, held no longer than
    ``command_timeout_s``; then the rods are braked (held at their lengths) until commands
    come again. Latency, rate and missed periods go to /diagnostics.
    """

    def __init__(self, **kwargs: Any) -> None:
        """The plant's set-up, long by design: parameters with their descriptors,
        publishers and subscriptions, timers, in the ros2/examples order."""
        super().__init__('plant_simulator', **kwargs)
        self.rate_hz, self.mode = declare_rate_and_mode(self)
        machine = declare_machine(self)
        substeps = declare(self, 'substeps', 1, 'RK4 substeps per period', read_only=True,
                           low=1, high=1000)
        self.duration_s = declare(self, 'scenario.duration_s', 0.0,
                                  'run length [s] (0: a program trajectory\'s planned end; '
                                  'else run until stopped)', read_only=True, low=0.0)
        scenario_name = declare(self, 'scenario.name', 'unnamed', 'scenario name',
                                read_only=True)
        disturbance_spec = declare_disturbance_spec(self)
        self.disturbance = make_disturbance(disturbance_spec)
        home = Kinematics(machine).home_pose().tolist()
        pose = declare(self, 'initial_pose', home, 'initial pose of the head (alpha [rad], '
                       'beta [rad], zp [m]); default: home (the gantry starts at home)',
                       read_only=True)
        self._declare_run_parameters()
        self.external_force_max_n = machine.external_force_max_n
        #: which joints a command must name (contract.driven_joints)
        self.kinematics = machine.kinematics
        self.plant = make_machine_plant(machine, 1.0 / self.rate_hz, substeps=substeps,
                                        pose=pose)
        # 0 s with a program trajectory: the run ends with the program, where nc/status
        # says (a feed override or hold moves it); until the first, where it is planned
        spec = declare_trajectory_spec(self)
        self.follows_program = float(self.duration_s) == 0.0 and spec['type'] == 'program'
        workpiece = declare_workpiece(self)
        #: the workpiece's cut (None: nothing is cut); its lines from nc/status
        self.cut: CutRun | None = None
        self.status_lines = ProgramLines()
        end_s, self.cut, piece = program_cut(spec, workpiece, machine, self.rate_hz,
                                             self.follows_program, self.line_at_step)
        if end_s is not None:
            self.duration_s = end_s
        self.total_steps = round(self.duration_s * self.rate_hz) if self.duration_s else None
        #: program runs: the newest nc/status's step (the end is known up to it), and
        #: whether the plant waits at a step for it (lockstep)
        self.status_through = -1
        self.waiting_status = False
        self.status_gate = StampGate('nc/status', self.rate_hz, self.stamp_window_s,
                                     first_max_ns=round(self.stamp_window_s * 1e9))

        self._create_publishers(machine.kinematics)
        self.diagnostics = Diagnostics(self, refresh=self.update_values)
        # what this plant runs, as built (the recorder writes it into the bag's metadata)
        self.diagnostics.values.update(plant_report(
            machine, disturbance_spec, scenario_name, self.duration_s, self.rate_hz,
            self.mode, workpiece if piece is not None else {}))
        subscribe_decoded(self, 'rod_forces/command', self.on_command, control_qos(self.mode),
                          self.diagnostics.drop, forward=self.pub_received)
        if self.follows_program or self.cut is not None:
            subscribe_decoded(self, 'nc/status', self.on_nc_status, LOCKSTEP_QOS,
                              self.diagnostics.drop)
        subscribe_decoded(self, 'disturbance/wrench', self.on_wrench, PUSH_QOS,
                          self.diagnostics.drop, forward=self.pub_pushes)
        self.stats = LoopStats()
        # a step's messages packed as CDR bytes (rclpy's conversion is off the critical path)
        self._state_cdr, self._tip_cdr = JointStateCodec(JOINT_NAMES), stamped_codec(WORLD_FRAME, 7)
        self._wrench_cdr = stamped_codec('tool_tip', 6)
        self.published_wall: dict[int, float] = {}
        self.external: Vec = (0.0, 0.0, 0.0)
        self.external_until = -1
        self.running = False
        self.finished = False
        self.braking = False
        self.late_counted = False
        self.waiting_since = 0.0
        self.started_wall = 0.0
        self.finished_wall = 0.0
        #: stamp, efforts (five) [N], wall time [s]
        self.latest: tuple[int, Vec5, float] | None = None
        self.step_force: list[float] = [0.0, 0.0, 0.0]  # disturbance of this step [N]
        self.period_s = 1.0 / self.rate_hz
        #: realtime: wall time of the next tick [s, time.monotonic()] (run_node calls
        #: on_deadline() then); None: no tick scheduled
        self.deadline: float | None = None
        #: realtime: the period after the current state, integrated with its command
        self.prepared: Any = None
        self.ready_since: float | None = None
        for key in ('braked_steps', 'late_commands', 'foreign_publishers',
                    'external_wrenches'):
            self.diagnostics.count(key, 0)
        self.start_timer = self.create_timer(0.05, self.try_start)
        self.create_timer(0.05, self.watchdog)
        self.diagnostics.set('OK', f'waiting for {self.wait_for} joint_states subscriber(s) '
                             'and a command publisher')

    def _declare_run_parameters(self) -> None:
        """Declare the start, stop, timeout and stamp parameters (part of __init__)."""
        self.wait_for = declare(self, 'wait_for_subscribers', 1,
                                'nodes subscribing to joint_states to wait for before the '
                                'first step (each reader matched)', read_only=True, low=0,
                                high=100)
        self.wait_for_command = declare(self, 'wait_for_command_subscribers', 1,
                                        'rod_forces/command subscribers (the plant included) '
                                        'to wait for before the first step', read_only=True,
                                        low=0, high=100)
        self.wait_for_reference = declare(
            self, 'wait_for_reference', False, 'also wait for a tip/reference and a '
            'joint_reference publisher before the first step (so that in realtime the '
            'controller has references from the first state on)', read_only=True)
        self.wait_for_data_readers = int(declare(
            self, 'wait_for_data_readers', 0, 'readers each data writer (/clock, joint_states, '
            'tip/state, disturbance/applied, rod_forces/received, disturbance/received, the '
            "cut's) has matched before the first step (bringup: 1, the recorder); every "
            'reader the graph knows of must have matched as well',
            read_only=True, low=0, high=100))
        self.start_delay_s = declare(self, 'start_delay_s', 0.5, 'wall time between the '
                                     'graph being ready and the first step (lets every '
                                     'endpoint match) [s]', read_only=True, low=0.0)
        self.hold_start = bool(declare(
            self, 'hold_start', False, 'true: the plant takes no step, however ready, until '
            'this is set false (bringup starts it held with the other nodes and releases it '
            'once the trajectory generator has its first references out); it can only be '
            'released, and only before the first step'))
        self.add_on_set_parameters_callback(self.on_hold_start)
        #: a run by hand ends with the plant's process (run_node's stop sequence, exit 0);
        #: bringup sets it false and stops the graph itself, in order
        self.exit_when_finished = bool(declare(
            self, 'exit_when_finished', True, 'true: the process ends (exit code 0, as on '
            'Ctrl-C: after its readers acknowledged the last state) once the run has '
            'finished or failed; false: it stays until stopped', read_only=True))
        #: set when the run is over and exit_when_finished: run_node then stops the node
        self.exit_requested = False
        self.command_timeout_s = declare(self, 'command_timeout_s', 1.0,
                                         'realtime: longest hold of the latest command '
                                         'before the rods are braked [s, wall]', low=1e-6,
                                         read_only=True)
        self.late_after_s = declare(self, 'late_after_s', 1.0,
                                    'lockstep: wall time after which a missing command is '
                                    'reported late (the plant still waits) [s]',
                                    low=1e-6, read_only=True)
        self.liveness_timeout_s = declare(
            self, 'liveness_timeout_s', 30.0, 'lockstep: wall time without the command for '
            'the current step after which the run ends with an error naming what is late '
            '(0: wait for ever) [s]', low=0.0, read_only=True)
        self.wrench_hold_s = declare(self, 'external_wrench_hold_s', 0.2,
                                     'sim time a disturbance/wrench message acts [s]',
                                     low=0.0, read_only=True)
        self.stamp_window_s = declare_stamp_window(self)

    def _create_publishers(self, kinematics: str) -> None:
        """Create the writers of the state, the disturbance, the commands and the cut
        (part of __init__)."""
        self.pub_clock = self.create_publisher(Clock, '/clock', DATA_QOS)
        self.pub_state = self.create_publisher(JointState, 'joint_states', DATA_QOS)
        self.pub_tip = self.create_publisher(PoseStamped, 'tip/state', DATA_QOS)
        self.pub_dist = self.create_publisher(WrenchStamped, 'disturbance/applied', DATA_QOS)
        # every command as it came, for the record: a user's shallow command writer may
        # lose samples for a lagging recorder, never for the plant, which reads them all
        self.pub_received = self.create_publisher(JointState, 'rod_forces/received',
                                                  LIVE_DATA_QOS)
        # every push likewise: a writer made mid-run may send before a niced recorder matched
        self.pub_pushes = self.create_publisher(WrenchStamped, 'disturbance/received',
                                                LIVE_DATA_QOS)
        self.pub_cut = None if self.cut is None else self.create_publisher(
            WrenchStamped, 'cutting/force', DATA_QOS)
        self.pub_surface = None if self.cut is None else self.create_publisher(
            MarkerArray, 'workpiece/markers', DATA_QOS)
        #: the writers whose readers the first step waits for (wait_for_data_readers)
        self.data_writers = (self.pub_state, self.pub_clock, self.pub_tip, self.pub_dist,
                             self.pub_received, self.pub_pushes,
                             *((self.pub_cut, self.pub_surface) if self.pub_cut else ()))
        #: steps between two surface markers (SURFACE_RATE_HZ of sim time); the stock sent
        self.surface_every = max(1, round(self.rate_hz / SURFACE_RATE_HZ))
        #: head_only cuts with the axis vertical, tcp with the tool's true axis
        self.cut_axis_vertical = kinematics != 'tcp'
        self.stock_sent = False

    # -- life cycle -------------------------------------------------------------------------

    def on_hold_start(self, params: Sequence[Any]) -> SetParametersResult:
        """``hold_start`` can be released (set false), not set again: refused, with the
        reason, unless the plant is held already (a hold is only for the start)."""
        for p in params:
            if p.name == 'hold_start' and p.value is True and not self.hold_start:
                return SetParametersResult(successful=False, reason=(
                    'hold_start can only be released (set false): a hold is for the start '
                    'only, and this plant is ' + ('running' if self.running else 'not held')))
        for p in params:
            if p.name == 'hold_start' and p.value is False:
                self.hold_start = False
        return SetParametersResult(successful=True)

    def try_start(self) -> None:
        """Start once the controller (and the requested subscribers) are matched."""
        now = time.monotonic()
        # matched by this writer, not only known to the graph: a reader that matches only
        # after the first state depends on the writer's history (eProsima/Fast-DDS#3822);
        # counted by node (a controller has two readers while it joins)
        if subscriber_nodes(self, 'joint_states') < self.wait_for \
                or self.count_subscribers('rod_forces/command') < self.wait_for_command \
                or self.count_publishers('rod_forces/command') < 1 \
                or (self.wait_for_reference
                    and (self.count_publishers('tip/reference') < 1
                         or self.count_publishers('joint_reference') < 1)) \
                or not readers_matched(self, self.data_writers, self.wait_for_data_readers):
            self.ready_since = None
            return
        if self.ready_since is None:
            self.ready_since = now
        if now - self.ready_since < self.start_delay_s or self.hold_start:
            return
        self.start_timer.cancel()
        self.running = True
        self.started_wall = time.monotonic()
        self.diagnostics.set('OK', f'running ({self.mode}, {self.rate_hz:g} Hz)')
        self.publish_state(self.started_wall)
        if self.mode == 'realtime':
            self.deadline = self.started_wall + self.period_s

    def publish_surface(self, stamp: int) -> None:
        """The workpiece's tiles cut since the last markers (the stock block the first
        time) on workpiece/markers, stamped ``stamp`` [ns]."""
        assert self.cut is not None and self.pub_surface is not None
        zmap = self.cut.cutter.zmap
        changed = zmap.take_changed()
        if changed or not self.stock_sent:
            self.pub_surface.publish(surface_markers(zmap, changed, stamp,
                                                     stock=not self.stock_sent))
            self.stock_sent = True

    def finish(self, level: str, message: str) -> None:
        """Stop stepping; publish the final /clock (the end of the last step taken, unless
        the state of this step is out already: a run that fails there), the workpiece's last
        cuts and the status."""
        if self.cut is not None and not self.finished:
            self.publish_surface(step_stamp(self.plant.steps, self.rate_hz))
        self.finished, self.running = True, False
        self.finished_wall = time.monotonic()
        self.deadline = None
        stamp = step_stamp(self.plant.steps, self.rate_hz)
        if self.published_wall.get(stamp) is None:  # not the step it stopped at again
            self.pub_clock.publish(Clock(clock=to_time(stamp)))
        self.diagnostics.stamp = stamp
        self.diagnostics.set(level, message)
        self.diagnostics.publish()
        self.exit_requested = self.exit_when_finished

    # -- stepping ---------------------------------------------------------------------------

    def publish_state(self, sampled_wall: float) -> None:
        """Publish /clock, the state, the tip and the disturbance of the current step.

        Args:
            sampled_wall: wall time the state stands for [s, time.monotonic()]: the
                command latency is measured from it (realtime: the tick).
        """
        k = self.plant.steps
        stamp = step_stamp(k, self.rate_hz)
        positions, rates = self.plant.joint_state_values()
        force = self.disturbance.force(k / self.rate_hz).tolist()
        if k < self.external_until:
            ext = self.external
            force = [force[0] + ext[0], force[1] + ext[1], force[2] + ext[2]]
        pose = None  # the tool's, once a step: the cut's, else after the controller's trigger
        if self.cut is not None:
            pose = tip, alpha, beta = self.plant.tool_pose_values()
            try:
                axis = None if self.cut_axis_vertical else cut_axis(alpha, beta)
                chip = self.cut.force(k, tip, axis)
            except CutAlarm as err:
                self.finish('ERROR', f'failed: {err}')
                return
            force = [force[0] + chip[0], force[1] + chip[1], force[2] + chip[2]]
            assert self.pub_cut is not None
            self.pub_cut.publish(self._wrench_cdr.encode(stamp, wrench_values(chip)))
            if k % self.surface_every == 0:
                self.publish_surface(stamp)
        self.step_force = force
        # joint_states first: it is the controller's trigger, the rest is off the critical path
        self.pub_state.publish(self._state_cdr.encode(stamp, positions, rates,
                                                      self.plant.applied_efforts))
        self.pub_clock.publish(encode_clock(stamp))
        tip, alpha, beta = pose or self.plant.tool_pose_values()
        self.pub_tip.publish(self._tip_cdr.encode(stamp, pose_values(tip, alpha, beta)))
        self.pub_dist.publish(self._wrench_cdr.encode(stamp, wrench_values(force)))
        self.published_wall[stamp] = sampled_wall
        self.published_wall.pop(step_stamp(k - 100, self.rate_hz), None)
        self.waiting_since = time.monotonic()
        self.late_counted = False
        self.diagnostics.stamp = stamp

    def advance(self, forces: Vec5 | None, prepared: Any = None,
                sampled_wall: float | None = None) -> None:
        """Integrate one period with ``forces`` held (or take ``prepared``), then publish.

        Args:
            forces: the five efforts held over the period [N]; None: every joint braked.
            prepared: the same period already integrated with ``forces`` (realtime).
            sampled_wall: wall time of the new state [s] (default: now).
        """
        try:
            if forces is None:
                self.plant.hold()
            elif prepared is not None:
                self.plant.commit(prepared)
            else:
                self.plant.step(forces, self.step_force)
        except PlantDivergedError as err:
            self.finish('ERROR', f'failed: {err}')
            return
        if (self.follows_program or self.cut is not None) and not self._program_goes_on():
            return
        if self.total_steps is not None and self.plant.steps >= self.total_steps:
            self._finish_run()
            return
        self.publish_state(time.monotonic() if sampled_wall is None else sampled_wall)

    def _finish_run(self) -> None:
        wall = time.monotonic() - self.started_wall
        self.finish('OK', f'finished: {self.plant.steps} steps, '
                    f'{self.plant.time_s:.3f} s of sim time in {wall:.3f} s of wall time '
                    f'({self.plant.time_s / wall:.2f}x real time)')

    def _program_goes_on(self) -> bool:
        """Program runs, lockstep: the state of this step is published only once an
        nc/status of this step or later says whether the run ends here (the end moves
        with a feed override or hold); until then the plant waits, as for a command."""
        if self.mode == 'lockstep' and self.status_through < self.plant.steps:
            if not self.waiting_status:
                self.waiting_status, self.waiting_since = True, time.monotonic()
                self.late_counted = False
            return False
        self.waiting_status = False
        return True

    def line_at_step(self, k: int) -> int:
        """The program line at step ``k``: the newest nc/status's at or before it."""
        return self.status_lines.at(k)

    def on_nc_status(self, msg: Any) -> None:
        """A program's status: the run's end (its last step) as known up to its stamp."""
        try:
            stamp, end_step, line = read_nc_status(msg)
        except BadMessage as err:
            self.diagnostics.drop('bad_nc_status', err)
            return
        step = step_of(stamp, self.rate_hz)
        try:  # a stray status (another writer, a far-future stamp) must not move the end
            self.status_gate.check(stamp)
            if end_step is not None and end_step < step:
                raise BadMessage(f'nc/status stamped {stamp} ns ends the run at step '
                                 f'{end_step}, before itself', 'bad_nc_status')
        except BadMessage as err:
            self.diagnostics.drop('nc_status', err)
            return
        self.status_gate.accept(stamp)
        self.status_through = step
        self.status_lines.add(step, line)
        if self.follows_program:
            self.total_steps = end_step
        if self.waiting_status and self.running and self._program_goes_on():
            if self.total_steps is not None and self.plant.steps >= self.total_steps:
                self._finish_run()
            else:
                self.publish_state(time.monotonic())

    def on_command(self, msg: Any) -> None:
        """A rod force command: in lockstep, the one stamped like the current state advances
        the plant; in realtime, it is integrated over the coming period now and taken at
        the next tick. Any other stamp is dropped and counted, and changes nothing.
        """
        now = time.monotonic()
        stamp = stamp_ns(msg.header.stamp)
        try:
            forces = read_joint_values(msg.name, msg.effort, 'rod_forces/command.effort',
                                       self.kinematics)
            try:
                self.plant.check_efforts(forces)
            except ValueError as err:
                raise BadMessage(f'rod_forces/command: {err}', 'clamped_gantry') from err
        except BadMessage as err:
            self.diagnostics.drop('bad_command', err)
            return
        current = step_stamp(self.plant.steps, self.rate_hz)
        if stamp != current:
            if stamp > current:
                why = 'future_command'
            elif self.mode == 'lockstep' or (self.latest is not None
                                             and stamp <= self.latest[0]):
                why = 'stale_command'
            else:
                why = ''
            if why:
                self.diagnostics.drop(why, BadMessage(
                    f'command stamped {stamp} ns while the plant is at {current} ns'))
                return
        sent = self.published_wall.get(stamp)
        if sent is not None:
            self.stats.latency(now - sent)
        self.latest = (stamp, forces, now)
        if not self.running or stamp != current:
            return
        if self.mode == 'lockstep':
            if sent is not None and now - sent > self.late_after_s:
                # late, and the watchdog may not have seen it (its timer starved, or the
                # state's publish itself took that long): counted and reported all the same
                self.report_late(f'rod_forces/command stamped t = {self.plant.time_s:.4f} s',
                                 'late_commands', f' (it came after {now - sent:.2f} s)')
            if self.diagnostics.level != 'OK':
                self.diagnostics.set('OK', f'running ({self.mode}, {self.rate_hz:g} Hz): '
                                     'commands again')
            self.advance(forces)
        else:
            # realtime: integrate the coming period now; the tick only has to publish
            try:
                self.prepared = self.plant.propose(forces, self.step_force)
            except PlantDivergedError:
                self.prepared = None  # the tick integrates again and reports

    def on_deadline(self) -> None:
        """Realtime: the tick; the lost periods are skipped (and counted) if it is late."""
        if self.deadline is None:
            return
        now = time.monotonic()
        self.tick_realtime(now)
        if self.deadline is None:  # the run finished in this tick
            return
        self.deadline += self.period_s
        if self.deadline <= now:
            lost = int((now - self.deadline) / self.period_s) + 1
            self.deadline += lost * self.period_s
            self.stats.skip(lost)

    def tick_realtime(self, now: float) -> None:
        """Realtime: one step per wall period with the latest command (``now``: the tick).

        A command is held for at most ``command_timeout_s``; then the rods are braked
        (held at their lengths, at rest) and ERROR is reported until commands come again,
        when the brake is released from rest at the held pose. Before the first command
        the plant waits at the first state, up to ``command_timeout_s``, then brakes.
        """
        if not self.running:
            return
        if self.latest is None and now - self.started_wall <= self.command_timeout_s:
            # the first command answers the first state: no step (and no brake) before it
            return
        previous = step_stamp(self.plant.steps, self.rate_hz)
        fresh = self.latest is not None and self.latest[0] == previous
        self.stats.tick(now, fresh)
        forces: Vec5 | None
        if self.latest is not None and now - self.latest[2] <= self.command_timeout_s:
            forces = self.latest[1]
            if self.braking:
                self.braking = False
                self.diagnostics.set('OK', f'commands again at t = {self.plant.time_s:.4f} '
                                     's: brake released')
        else:
            forces = None
            if not self.braking:
                self.braking = True
                self.diagnostics.set('ERROR', f'braked at t = {self.plant.time_s:.4f} s: no '
                                     f'command for {self.command_timeout_s} s (rods held)')
        if self.braking:
            self.diagnostics.count('braked_steps')
        prepared, self.prepared = self.prepared, None
        if not fresh or forces is None or prepared is None \
                or prepared.from_step != self.plant.steps:
            prepared = None
        self.advance(forces, prepared, now)

    def watchdog(self) -> None:
        """Wall-clock checks: a late command (lockstep: reported, then the liveness
        deadline ends the run), and a second publisher of the plant's own topics."""
        foreign = max(self.count_publishers('/clock'), self.count_publishers('joint_states')) - 1
        if foreign > 0 and self.diagnostics.values.get('other_publishers_now') != str(foreign):
            self.diagnostics.count('foreign_publishers', foreign)
            self.get_logger().error(
                f'{foreign} other publisher(s) of /clock or joint_states on this domain '
                '(a second graph?): their messages are dropped by stamp where they clash')
        self.diagnostics.values['other_publishers_now'] = str(max(foreign, 0))
        if self.mode != 'lockstep' or not self.running:
            return
        waited = time.monotonic() - self.waiting_since
        t = self.plant.time_s
        if self.waiting_status:
            what = f'nc/status of the step t = {t:.4f} s (does the program end here?)'
            counter = 'late_statuses'
        else:
            what, counter = f'rod_forces/command stamped t = {t:.4f} s', 'late_commands'
        if waited > self.late_after_s:
            self.report_late(what, counter)
        if self.liveness_timeout_s > 0 and waited > self.liveness_timeout_s:
            self.finish('ERROR', f'failed: no {what} within the liveness deadline of '
                        f'{self.liveness_timeout_s:g} s (wall); sim time stopped there')

    def report_late(self, what: str, counter: str, detail: str = '') -> None:
        """Count ``counter`` and report WARN, once per step, for a wait beyond
        ``late_after_s`` for ``what``."""
        if self.late_counted:
            return
        self.late_counted = True
        self.diagnostics.count(counter)
        self.diagnostics.set('WARN', f'waiting for {what} for more than '
                             f'{self.late_after_s:g} s{detail}', throttle=True)

    def on_wrench(self, msg: Any) -> None:
        """A push from outside: acts for ``external_wrench_hold_s`` from the next step.

        Unstamped (stamp 0, as from a terminal) or stamped within ``stamp_window_s`` of
        the current step; larger than ``machine.external_force_max_n``: dropped, counted.
        """
        try:
            force = read_push(msg, step_stamp(self.plant.steps, self.rate_hz),
                              self.stamp_window_s, self.external_force_max_n)
        except BadMessage as err:
            self.diagnostics.drop('bad_wrench', err)
            return
        self.external = force
        self.external_until = self.plant.steps + 1 + round(self.wrench_hold_s * self.rate_hz)
        self.diagnostics.count('external_wrenches')

    def update_values(self) -> None:
        """Refresh the diagnostic values (just before each /diagnostics publication)."""
        values = self.diagnostics.values
        values['steps'] = str(self.plant.steps)
        values['sim_time_s'] = f'{self.plant.time_s:.6f}'
        values['saturated_steps'] = str(self.plant.saturated_steps)
        if self.running or self.finished:
            end = self.finished_wall if self.finished else time.monotonic()
            wall = max(end - self.started_wall, 1e-9)
            values['real_time_factor'] = f'{self.plant.time_s / wall:.3f}'
        for key, value in self.stats.summary().items():
            values[key] = f'{value:.4f}'


def main(args: list[str] | None = None) -> int:
    """Run the node (``ros2 run engraver_ros plant_simulator``)."""
    return run_node(PlantSimulator, args)


if __name__ == '__main__':
    sys.exit(main())
