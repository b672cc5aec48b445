"""controller: joint_reference + joint_states -> rod_forces/command, with a selectable law.

The law runs in the machine's five joints (gantry_x, gantry_y, rod_1..3;
:mod:`engraver_ros.core.machine_control`). With ``machine.kinematics`` head_only the
gantry is clamped: the rods get the head's law (the paper's, bit for bit) and the gantry
efforts are 0; with tcp the law's five efforts drive the coupled machine.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from ..contract import JOINT_NAMES, BadMessage, read_joint_values, stamp_ns, step_of
from ..core import (
    DEFAULT_GAINS,
    LAW_NAMES,
    ControllerConfig,
    MachineParams,
    WorkspaceError,
    home_rod_mass,
    late_gain_margins,
)
from ..core.machine_control import MachineLaw
from ..core.scenario import GAIN_MAX, GANTRY_DEFAULT_GAINS
from ..core.stats import LoopStats
from .codec import JointStateCodec
from .diagnostics import Diagnostics
from .messages import read_joint_reference
from .parameters import (
    check_value,
    declare,
    declare_machine,
    declare_rate_and_mode,
    declare_stamp_window,
)
from .qos import JOIN_QOS, LIVE_DATA_QOS, READER_QOS, control_qos
from .readers import HistoryRenewal, ReadersGate
from .runner import WithHooks, run_node
from .stamps import StampGate
from .topics import subscribe_decoded

__all__ = ['Controller', 'main']

Vec5 = tuple[float, float, float, float, float]
#: A joint reference (positions [m], rates [m/s], accelerations [m/s^2]) and a measured
#: state (positions [m], rates [m/s]), five joints each, as plain floats.
Reference = tuple[Vec5, Vec5, Vec5]
State = tuple[Vec5, Vec5]

#: Wall time without a new sample after which a joining controller takes the newest state
#: of the plant's history as the one the plant waits for [s]. Should the burst pause
#: longer, an older state is answered first: the plant drops that command as stale
#: (counted), and the newest is answered when it comes.
JOIN_SETTLE_S = 0.25

#: Wall time a joining controller waits for a writer's history before it makes the reader
#: anew [s] (readers.HistoryRenewal): the state reader's while it has no state
#: (``join_reader_renewals``), the reference reader's while a state waits and no
#: reference has come (``reference_reader_renewals``). A plant that has not stepped yet
#: has no history, and the renewals then change nothing.
JOIN_RENEW_S = 2.0

#: Endings of the gain parameters (controller.<law>.<gain>).
_GAINS = ('.kp', '.kd', '.gantry_kp', '.gantry_kd')

_UNITS = {'pd': ('N/m', 'N s/m'), 'pd_gravity': ('N/m', 'N s/m'),
          'computed_torque': ('1/s^2', '1/s')}


class Controller(Node, WithHooks):
    """Computes the rod forces for each measured state, with the reference of its stamp.

    lockstep: the command for the state stamped t uses the reference stamped t (it is
    produced ahead); a state waits for its reference as long as it takes (after
    ``reference_timeout_s`` of wall time the wait is reported as ERROR and counted
    ``late_references``); nothing ever replaces the law's answer, and a law that fails
    ends the run (status 'failed: ...'). realtime: the newest reference not after the
    state is used; with none, or one older than ``reference_timeout_s`` (sim), no command
    is sent (counted ``unanswered_states``) and the plant brakes if commands stop.
    Stamps are gated (StampGate): off the grid, old, or beyond ``stamp_window_s`` from
    the newest accepted one, a message is dropped and counted without changing anything.
    The law and gains can be changed at run time; the change applies from the next command.
    """

    def __init__(self, **kwargs: Any) -> None:
        """Declare the law's parameters, its readers and writer, and its timers.

        Longer than a function should be, by design: the node's whole set-up in the
        ros2/examples order (parameters with their descriptors, publishers and
        subscriptions, timers), each parameter declared beside what reads it.
        """
        super().__init__('controller', **kwargs)
        self.rate_hz, self.mode = declare_rate_and_mode(self)
        self.machine: MachineParams = declare_machine(self)
        self.law_name = declare(self, 'controller.law', 'computed_torque',
                                'control law: pd (eq. 10), pd_gravity (eq. 11) or '
                                'computed_torque (eq. 12)', choices=LAW_NAMES)
        self.gains: dict[str, tuple[list[float], list[float]]] = {}
        self.gantry_gains: dict[str, tuple[list[float], list[float]]] = {}
        self.clamped = self.machine.kinematics == 'head_only'
        for law in LAW_NAMES:
            kp_unit, kd_unit = _UNITS[law]
            kp0, kd0 = DEFAULT_GAINS[law]
            kp = declare(self, f'controller.{law}.kp', [float(kp0)] * 3,
                         f'{law} proportional gain per rod [{kp_unit}]', low=0.0,
                         high=GAIN_MAX['kp'])
            kd = declare(self, f'controller.{law}.kd', [float(kd0)] * 3,
                         f'{law} derivative gain per rod [{kd_unit}]', low=0.0,
                         high=GAIN_MAX['kd'])
            self.gains[law] = (list(kp), list(kd))
            gkp0, gkd0 = GANTRY_DEFAULT_GAINS[law]
            gkp = declare(self, f'controller.{law}.gantry_kp', [float(v) for v in gkp0],
                          f'{law} proportional gain of gantry_x, gantry_y [{kp_unit}]',
                          low=0.0, high=GAIN_MAX['kp'])
            gkd = declare(self, f'controller.{law}.gantry_kd', [float(v) for v in gkd0],
                          f'{law} derivative gain of gantry_x, gantry_y [{kd_unit}]',
                          low=0.0, high=GAIN_MAX['kd'])
            self.gantry_gains[law] = (list(gkp), list(gkd))
        self.mass_scale = declare(self, 'controller.model.mass_scale', 1.0,
                                  "controller model's masses over the machine's [-]",
                                  low=1e-3, high=1e3)
        self.payload_kg = declare(self, 'controller.model.payload_kg', 0.0,
                                  "controller model's tool-tip payload [kg]", low=0.0)
        self.force_limit_n = declare(self, 'controller.force_limit_n',
                                     self.machine.rod_force_max_n,
                                     'saturation of the commanded rod forces [N], at most '
                                     'machine.rod_force_max_n', low=1e-6,
                                     high=self.machine.rod_force_max_n)
        self.reference_timeout_s = declare(
            self, 'reference_timeout_s', 1.0, 'lockstep: wall time a state may wait for its '
            'reference; realtime: largest age of the reference in sim time [s]', low=1e-6,
            read_only=True)
        self.state_timeout_s = declare(self, 'state_timeout_s', 1.0,
                                       'wall time without joint_states before ERROR [s]',
                                       low=1e-6, read_only=True)
        self.stamp_window_s = declare_stamp_window(self)
        self.wait_for_readers = int(declare(
            self, 'wait_for_readers', 1, 'rod_forces/command readers matched before the first '
            'command goes out (it waits, as the plant waits for it): the commands are '
            'volatile, and a reader that matched late would miss the first ones (bringup: '
            '2, the plant and the recorder)', read_only=True, low=0, high=100))
        #: a command that waits for its readers: stamp [ns], the efforts [N], the law
        self.held: tuple[int, Any, MachineLaw] | None = None
        self.laws = self.build_laws()
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)

        self.publisher = self.create_publisher(JointState, 'rod_forces/command', LIVE_DATA_QOS)
        # the first commands are volatile: a reader that matched late would miss them
        self.command_gate = ReadersGate(self, [(self.publisher, self.wait_for_readers)],
                                        self.send_held)
        self.diagnostics = Diagnostics(self, refresh=self.refresh_values)
        subscribe_decoded(self, 'joint_states', self.on_live_state, control_qos(self.mode),
                          self.diagnostics.drop)
        #: lockstep: a reader of the plant's newest state from its writer's history, so
        #: that a controller started (or restarted) while the plant waits answers that
        #: state. The history arrives as a burst: the newest of it is answered once the
        #: burst is over (JOIN_SETTLE_S); the reader goes once the live one delivers.
        self.join: HistoryRenewal | None = None
        self.join_candidate: Any = None
        self.join_due = 0.0
        self.live = False
        if self.mode == 'lockstep':
            self.join = HistoryRenewal(
                self, 'joint_states', lambda: subscribe_decoded(
                    self, 'joint_states', self.on_join_state, JOIN_QOS, self.diagnostics.drop),
                'join_reader_renewals', self.diagnostics.count, JOIN_RENEW_S)
        #: whether any reference has come (a joiner's reference history, or the live ones)
        self.references_heard = False
        self.reference_reader = HistoryRenewal(
            self, 'joint_reference', lambda: subscribe_decoded(
                self, 'joint_reference', self.on_reference, READER_QOS, self.diagnostics.drop),
            'reference_reader_renewals', self.diagnostics.count, JOIN_RENEW_S)
        self.stats = LoopStats()
        self._codec = JointStateCodec(JOINT_NAMES)  # every command's bytes
        self.create_timer(0.02, self.watchdog)
        # references by stamp, in increasing stamp order (the oldest first)
        self.references: dict[int, Reference] = {}
        self.reference_stamps: deque[int] = deque()
        self.state_gate = StampGate('joint_states', self.rate_hz, self.stamp_window_s)
        self.reference_gate = StampGate('joint_reference', self.rate_hz, self.stamp_window_s)
        #: lockstep: the state waiting for its reference: stamp [ns], state, wall time [s],
        #: and whether its wait was counted late
        self.pending: tuple[int, State, float, bool] | None = None
        self.last_state_wall = time.monotonic()
        #: wall time the node was ready [s]: ``first_command_after_s`` counts from it
        self.created_wall = time.monotonic()
        self.started = False
        self.switched = True
        self.failed = False
        for key in ('commands', 'force_limited_commands', 'unanswered_states',
                    'late_references', 'law_failures'):
            self.diagnostics.count(key, 0)
        self.report_config()
        self.check_margins()
        self.diagnostics.set('OK', 'waiting for joint_states '
                             f'({self.laws[self.law_name].describe()})')

    def check_margins(self) -> None:
        """Realtime: warn when the law's rod gains leave the sampled loop unstable once a
        command comes a period late (the plant then applies it a tick after; at a low rate
        the 1 kHz defaults have no margin left for that)."""
        if self.mode != 'realtime':
            return
        kp, kd = self.gains[self.law_name]
        margin, late = late_gain_margins(self.law_name, kp, kd, self.rate_hz,
                                         home_rod_mass(self.machine))
        if late < 1.0:
            self.get_logger().warning(
                f'{self.law_name} at {self.rate_hz:g} Hz: the loop has a gain margin of '
                f'{margin:.2f} as set but is unstable with a command one period late, which '
                'a loaded machine makes happen in realtime: the plant may diverge; lower the '
                'gains or raise rate_hz (docs/model.md, "Gains")')

    # -- parameters -------------------------------------------------------------------------

    def config(self) -> ControllerConfig:
        """The current law, gains and model as a core configuration."""
        return ControllerConfig(law=self.law_name, gains=dict(self.gains),
                                mass_scale=self.mass_scale, payload_kg=self.payload_kg,
                                force_limit_n=self.force_limit_n,
                                gantry_gains=dict(self.gantry_gains))

    def build_laws(self) -> dict[str, MachineLaw]:
        """One law object per name, each with its gains and its own model."""
        config = self.config()
        return {name: config.make_machine_law(self.machine, name) for name in LAW_NAMES}

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse an unknown law or a bad gain, with the reason."""
        for p in params:
            reason = None
            if p.name == 'controller.law':
                reason = check_value(p.value, None, None, LAW_NAMES)
            elif p.name.startswith('controller.') and p.name.endswith(_GAINS):
                values = list(p.value) if p.value is not None else []
                gantry = p.name.rsplit('.', 1)[1].startswith('gantry_')
                kind = p.name.rsplit('.', 1)[1].removeprefix('gantry_')
                reason = check_value(values, 0.0, GAIN_MAX[kind], None)
                count = 2 if gantry else 3
                if reason is None and len(values) != count:
                    reason = (f'needs {count} values (one per '
                              f'{"gantry axis" if gantry else "rod"}), got {len(values)}')
            elif p.name == 'controller.model.mass_scale':
                reason = check_value(p.value, 1e-3, 1e3, None)
            elif p.name in ('controller.model.payload_kg',):
                reason = check_value(p.value, 0.0, None, None)
            elif p.name == 'controller.force_limit_n':
                reason = check_value(p.value, 1e-6, self.machine.rod_force_max_n, None)
            if reason is not None:
                return SetParametersResult(successful=False, reason=f'{p.name} {reason}')
        return SetParametersResult(successful=True)

    def on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply accepted changes: the next command uses the new law or gains."""
        rebuild = False
        for p in params:
            if p.name == 'controller.law':
                self.law_name = str(p.value)
                self.switched = True
            elif p.name.startswith('controller.') and p.name.endswith(_GAINS):
                law, key = p.name.split('.')[1], p.name.split('.')[2]
                table = self.gantry_gains if key.startswith('gantry_') else self.gains
                kp, kd = table[law]
                table[law] = (list(p.value), kd) if p.name.endswith('kp') \
                    else (kp, list(p.value))
                rebuild = True
            elif p.name == 'controller.model.mass_scale':
                self.mass_scale, rebuild = float(p.value), True
            elif p.name == 'controller.model.payload_kg':
                self.payload_kg, rebuild = float(p.value), True
            elif p.name == 'controller.force_limit_n':
                self.force_limit_n, rebuild = float(p.value), True
        if rebuild:
            self.laws = self.build_laws()
            self.switched = True
        self.report_config()
        self.check_margins()

    def report_config(self) -> None:
        """Put the law, every law's gains and the model in use into the /diagnostics values
        (the recorder writes the first ones it receives into the bag's metadata)."""
        values = self.diagnostics.values
        # the law in use: a switch shows from its first command on, with law_since_step
        # (set together in command(); a status between the two named the new law with the
        # old step)
        values.setdefault('law', self.law_name)
        values['gains_json'] = json.dumps(
            {law: {'kp': [float(v) for v in kp], 'kd': [float(v) for v in kd],
                   'gantry_kp': [float(v) for v in self.gantry_gains[law][0]],
                   'gantry_kd': [float(v) for v in self.gantry_gains[law][1]]}
             for law, (kp, kd) in self.gains.items()})
        values['kinematics'] = self.machine.kinematics
        values['model_json'] = json.dumps({
            'mass_scale': float(self.mass_scale), 'payload_kg': float(self.payload_kg),
            'force_limit_n': float(self.force_limit_n)})

    # -- data -------------------------------------------------------------------------------

    def on_reference(self, msg: Any) -> None:
        """Buffer a reference by stamp; answer a state that waited for it.

        Accepted stamps are on the step grid, after the newest buffered one and within
        ``stamp_window_s`` of it (of the newest state before any reference); others are
        dropped and counted, and change nothing.
        """
        self.references_heard = True
        try:
            stamp, ref = read_joint_reference(msg, self.machine.kinematics)
            gate = self.reference_gate
            gate.check(stamp, None if gate.last >= 0 else
                       (self.state_gate.last if self.state_gate.last >= 0 else None))
        except BadMessage as err:
            self.diagnostics.drop('bad_reference', err)
            return
        self.reference_gate.accept(stamp)
        self.references[stamp] = ref
        self.reference_stamps.append(stamp)
        if self.pending is not None and self.pending[0] == stamp:
            state = self.pending[1]
            self.pending = None
            self.command(stamp, ref, state)

    def on_live_state(self, msg: Any) -> None:
        """A state from the live reader: answered at once."""
        self.live = True
        self.join_candidate = None
        self.on_state(msg)

    def on_join_state(self, msg: Any) -> None:
        """A state from the plant's history (joining a running graph): the newest is kept
        and answered when the burst is over, unless the live reader has it first."""
        if not self.live:
            self.join_candidate = msg
            self.join_due = time.monotonic() + JOIN_SETTLE_S

    def on_state(self, msg: Any) -> None:
        """Answer each state with a command stamped like it.

        lockstep: with the reference of its stamp, waiting for it as long as it takes
        (never a substitute). realtime: with the newest reference not after it.
        """
        stamp = stamp_ns(msg.header.stamp)
        try:
            self.state_gate.check(stamp)
            names = msg.name
            mode = self.machine.kinematics
            state = (read_joint_values(names, msg.position, 'joint_states.position', mode),
                     read_joint_values(names, msg.velocity, 'joint_states.velocity', mode))
        except BadMessage as err:
            if err.reason == 'old_stamp' and stamp == self.state_gate.last:
                return  # the same state on the join reader and the live one
            self.diagnostics.drop('bad_state', err)
            return
        self.state_gate.accept(stamp)
        self.last_state_wall = time.monotonic()
        self.stats.tick(self.last_state_wall, stamp in self.references)
        self.started = True
        self.diagnostics.stamp = stamp
        if self.pending is not None:  # the plant moved on without this controller's answer
            self.diagnostics.count('unanswered_states')
            self.pending = None
        # keep the newest reference not after the state (realtime falls back on it)
        stamps, refs = self.reference_stamps, self.references
        while len(stamps) > 1 and stamps[1] <= stamp:
            del refs[stamps.popleft()]
        ref = refs.get(stamp)
        if ref is not None:
            self.command(stamp, ref, state)
        elif self.mode == 'lockstep':
            self.pending = (stamp, state, self.last_state_wall, False)
        else:
            self.command_realtime(stamp, state)

    def command_realtime(self, stamp: int, state: State) -> None:
        """Realtime: the newest reference not after the state, unless older than the timeout.

        Without one, no command is sent (the plant brakes when commands stop): a zero or
        held force is never substituted.
        """
        stamps = self.reference_stamps
        if not stamps or stamps[0] > stamp:
            self.unanswered(stamp, 'no joint_reference at or before this state')
            return
        best = stamps[0]  # the newest not after the state (on_state dropped older ones)
        age_s = (stamp - best) * 1e-9
        if age_s > self.reference_timeout_s:
            self.unanswered(stamp, f'joint_reference stale by {age_s:.3f} s')
            return
        self.command(stamp, self.references[best], state)

    def command(self, stamp: int, ref: Reference, state: State) -> None:
        """Publish the active law's forces for ``state`` (finite, within the force limit)."""
        law = self.laws[self.law_name]
        try:
            command = law.command_clamped if self.clamped else law.command_values
            forces = command(ref[0], ref[1], ref[2], state[0], state[1])
            if not all(math.isfinite(f) for f in forces):
                raise ValueError(f'non-finite joint efforts {list(forces)}')
            if law.unsaturated.tolist() != list(forces):  # clipped at the force limit
                self.diagnostics.count('force_limited_commands')
        except (WorkspaceError, ValueError) as err:
            self.diagnostics.count('law_failures')
            if self.mode == 'lockstep':
                # nothing may replace the law's answer: the run cannot go on
                self.failed = True
                self.diagnostics.set('ERROR', f'failed: {law.name} at t = {stamp * 1e-9:.4f} s:'
                                     f' {err}')
                self.diagnostics.publish()
            else:
                self.unanswered(stamp, f'law failed: {err}')
            return
        if not self.command_gate.open:
            self.held = (stamp, forces, law)  # the gate sends it
            self.diagnostics.set('OK', f'waiting for {self.wait_for_readers} '
                                 'rod_forces/command reader(s) before the first command')
            return
        self.send(stamp, forces, law)

    def send(self, stamp: int, forces: Any, law: MachineLaw) -> None:
        """Publish the command of ``stamp`` and account for it."""
        # packed bytes: the writer is volatile and recycles its buffers, and rclpy's
        # serializer leaves a former message's bytes in the padding (codec: zeros)
        self.publisher.publish(self._codec.encode(stamp, effort=forces))
        self.stats.latency(time.monotonic() - self.last_state_wall)
        if 'first_command_after_s' not in self.diagnostics.values:  # joining time
            self.diagnostics.values['first_command_after_s'] = \
                f'{time.monotonic() - self.created_wall:.3f}'
        self.diagnostics.count('commands')
        if self.switched:
            self.switched = False
            self.diagnostics.values['law_since_step'] = str(step_of(stamp, self.rate_hz))
            self.diagnostics.values['law'] = self.law_name
            self.diagnostics.values['gains'] = law.describe()
            self.diagnostics.set('OK', f'commanding with {law.describe()}')
            self.diagnostics.publish()  # stamped with this step: the bag shows when
        elif self.diagnostics.level != 'OK':
            self.diagnostics.set('OK', f'commanding with {law.describe()}')

    def send_held(self) -> None:
        """Send the command kept before ``wait_for_readers`` readers matched, if any."""
        if self.held is not None:
            held, self.held = self.held, None
            self.send(*held)

    def unanswered(self, stamp: int, why: str) -> None:
        """Realtime: send no command for ``stamp``; count it and report ERROR."""
        self.diagnostics.count('unanswered_states')
        self.diagnostics.set('ERROR', f'no command for t = {stamp * 1e-9:.4f} s: {why}',
                             throttle=True)

    def refresh_values(self) -> None:
        """Loop timing for /diagnostics: state received -> command sent; missed: no reference."""
        for key, value in self.stats.summary().items():
            self.diagnostics.values[f'compute_{key}'] = f'{value:.4f}'

    def watchdog(self) -> None:
        """Wall-clock checks: report (never replace) a reference that is late; no states."""
        now = time.monotonic()
        if self.join is not None and self.live:
            self.join.close()  # not from within its own callback
            self.join = None
        if self.join_candidate is not None and now >= self.join_due:
            msg, self.join_candidate = self.join_candidate, None
            self.diagnostics.receiving = ('joint_states', msg)  # a refusal names this one
            self.on_state(msg)
        # a joiner's history readers, made anew while their history does not come
        if self.join is not None:
            self.join.poll(now, not self.started and self.join_candidate is None)
        self.reference_reader.poll(now, self.pending is not None and not self.references_heard)
        pending = self.pending
        if pending is not None and now - pending[2] > self.reference_timeout_s:
            if not pending[3]:
                self.diagnostics.count('late_references')
                self.pending = (pending[0], pending[1], pending[2], True)
            self.diagnostics.set('ERROR', f'waiting for joint_reference stamped '
                                 f'{pending[0] * 1e-9:.4f} s for {now - pending[2]:.1f} s',
                                 throttle=True)
        # realtime only: in lockstep the plant owns time and reports a stalled loop itself
        # (and no states after its last step is the end of the run, not a fault)
        if self.mode == 'realtime' and self.started \
                and now - self.last_state_wall > self.state_timeout_s \
                and self.diagnostics.level == 'OK' and not self.failed:
            self.diagnostics.set('WARN', f'no joint_states for {self.state_timeout_s} s')


def main(args: list[str] | None = None) -> int:
    """Run the node (``ros2 run engraver_ros controller``)."""
    return run_node(Controller, args)


if __name__ == '__main__':
    sys.exit(main())
