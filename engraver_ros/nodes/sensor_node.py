"""sensor_node: the test system's instruments, read from the plant's truth topics.

Emulates the experiment's sensors (paper, section 6): a tension sensor on each telescopic
rod and a displacement sensor on the tool tip; and the gantry's linear encoders.

Subscribes:
    joint_states (sensor_msgs/JointState): the five joints; rod efforts [N], positive
        extending the rod, and the gantry positions [m].
    tip/state (geometry_msgs/PoseStamped): the true tool tip, world [m].
    tip/reference (trajectory_msgs/MultiDOFJointTrajectory): the reference tip [m],
        published ahead of the plant (transient local).

Publishes (every ``rate_hz / sensors.rate_hz``-th plant sample, chosen by step index):
    sensors/rod_N/wrench (geometry_msgs/WrenchStamped), N = 1..3: frame ``rod_N`` (z along
        the rod from the Hooke joint B_N to the ball joint b_N); force.z is the measured
        axial force [N], positive pushing the platform away (compression), tension
        negative. An actuator force that extends the rod pushes the platform away, so an
        ideal sensor reads the joint_states effort unchanged.
    sensors/tip_displacement (geometry_msgs/Vector3Stamped): frame world (= base_link with
        the gantry at home), the measured deviation of the tip, true minus reference at the
        same stamp [m].
    sensors/gantry_encoders (sensor_msgs/JointState): gantry_x, gantry_y: the linear
        encoders' readings of the gantry's positions [m] (position only).
    machine/markers (visualization_msgs/MarkerArray): the machine (gantry, carriage, rods,
        platforms, tool) and the recent tool path, frame world, from the true joints (the
        head's pose by forward kinematics), at ``markers.rate_hz`` of sim time (30 Hz: the
        steps where floor(k * 30 / rate_hz) steps up; 0 = none), for Foxglove's 3D panel
        (docs/visualization.md).
    /diagnostics: counts of published, dropped and unmatched samples.

A tip/state whose reference is not there yet waits for it (the reference chain may lag
under load; the output must not depend on that). A state skipped by a later reference
(or beyond the buffer) has no displacement output and is counted as ``missing_reference``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ..contract import (
    GANTRY_NAMES,
    ROD_NAMES,
    TIP_JOINT,
    BadMessage,
    read_joint_values,
    stamp_ns,
    step_of,
)
from ..core.kinematics import WorkspaceError
from ..core.machine_kinematics import MachineKinematics
from ..core.sensors import SensorChannel, decimation
from ..viz.geometry import machine_geometry
from ..viz.markers import PathTrail, machine_markers
from .codec import JointStateCodec, stamped_codec
from .diagnostics import Diagnostics
from .messages import wrench_values
from .parameters import declare, declare_machine, declare_rate_and_mode, declare_stamp_window
from .qos import DATA_QOS, READER_QOS
from .readers import ReadersGate, has_publisher
from .runner import WithHooks, run_node
from .stamps import StampGate
from .topics import subscribe_decoded

__all__ = ['FORCE_STREAMS', 'MAX_BUFFERED_REFERENCES', 'SensorNode', 'main']

#: Noise streams of the rod force channels (rod_1..rod_3); the displacement axes and the
#: gantry encoders (gantry_x, gantry_y) follow.
FORCE_STREAMS = (0, 1, 2)
DISPLACEMENT_STREAMS = (3, 4, 5)
ENCODER_STREAMS = (6, 7)

#: Drain after a stop signal: quiet time that ends it, and its longest time [s, wall].
DRAIN_QUIET_S = 0.5
#: The quiet time once joint_states and tip/state have no publisher left: what they
#: sent was acknowledged before they went, so it is in this process's queues [s, wall].
DRAIN_GONE_QUIET_S = 0.2
DRAIN_LIMIT_S = 10.0

#: Cap on references buffered ahead of the plant (the oldest go first beyond it).
MAX_BUFFERED_REFERENCES = 100_000

BASE_FRAME = 'world'

Point = tuple[float, float, float]


class SensorNode(Node, WithHooks):
    """Tension sensors on the three rods, a tool tip displacement sensor, gantry encoders.

    Attributes:
        rate_hz: plant rate [Hz].
        sensor_rate_hz: output rate [Hz].
        decimation: plant samples per output sample.
        force_channels: the rods' channels, rod_1..rod_3.
        displacement_channels: the tip deviation's channels, x, y, z.
        encoder_channels: the gantry encoders' channels, gantry_x, gantry_y.
        diagnostics: counters (``counters``: published_*, dropped_*, missing_reference...).

    Raises:
        rclpy.exceptions.ParameterException: a parameter is invalid (the message names it),
            e.g. ``sensors.rate_hz`` does not divide ``rate_hz`` or a noise is negative.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sensor_node', **kwargs)
        try:
            self._declare()
        except Exception:
            self.destroy_node()
            raise

        # the readings packed as CDR bytes (no rclpy message conversion a step)
        self._wrench_cdrs = [stamped_codec(name, 6) for name in ROD_NAMES]
        self._wrench_pubs: list[Publisher] = [self.create_publisher(
            WrenchStamped, f'sensors/{name}/wrench', DATA_QOS) for name in ROD_NAMES]
        self._disp_cdr = stamped_codec(BASE_FRAME, 3)
        self._disp_pub = self.create_publisher(Vector3Stamped, 'sensors/tip_displacement',
                                               DATA_QOS)
        self._encoder_cdr = JointStateCodec(GANTRY_NAMES)
        self._encoder_pub = self.create_publisher(JointState, 'sensors/gantry_encoders',
                                                  DATA_QOS)
        self._marker_pub = self.create_publisher(MarkerArray, 'machine/markers',
                                                 DATA_QOS)

        self._inputs = 0  # messages received (the drain watches it)
        window_s = declare_stamp_window(self)
        self._joint_gate = StampGate('joint_states', self.rate_hz, window_s)
        self._state_gate = StampGate('tip/state', self.rate_hz, window_s)
        self._reference_gate = StampGate('tip/reference', self.rate_hz, window_s)
        self._references: dict[int, Point] = {}
        #: output states whose reference has not come yet, by stamp (oldest first)
        self._pending: dict[int, Point] = {}
        self._started = False

        self.diagnostics = Diagnostics(self)
        # its inputs only once its outputs' readers have matched (the recorder: what it
        # publishes then reaches it live, not by a late joiner's history)
        outputs = (*self._wrench_pubs, self._disp_pub, self._encoder_pub, self._marker_pub)
        self._inputs_gate = ReadersGate(
            self, [(pub, self.wait_for_readers) for pub in outputs], self._subscribe)
        self.diagnostics.values.update({
            'rate_hz': f'{self.rate_hz:g}', 'sensors.rate_hz': f'{self.sensor_rate_hz:g}',
            'decimation': str(self.decimation), 'mode': self.mode})
        for key in ('published_wrenches', 'published_displacements', 'published_encoders',
                    'published_markers', 'missing_reference'):
            self.diagnostics.count(key, 0)
        self._status('OK', 'waiting for joint_states and tip/state')

    def _subscribe(self) -> None:
        """Subscribe to the inputs (once every output has its readers)."""
        drop = self.diagnostics.drop
        subscribe_decoded(self, 'joint_states', self._on_joint_states,
                          READER_QOS, drop)
        subscribe_decoded(self, 'tip/state', self._on_tip_state, READER_QOS, drop)
        subscribe_decoded(self, 'tip/reference', self._on_tip_reference,
                          READER_QOS, drop)

    # -- parameters --------------------------------------------------------------------------

    def _declare(self) -> None:
        self.rate_hz, self.mode = declare_rate_and_mode(self)
        self.wait_for_readers = int(declare(
            self, 'wait_for_readers', 0, 'readers each output topic has matched before the '
            'node reads its inputs (bringup: 1, the recorder); every reader the graph knows '
            'of must have matched as well', read_only=True, low=0, high=100))
        given_rate_hz = float(declare(
            self, 'sensors.rate_hz', 0.0,
            'output rate of the sensors [Hz]; 0 (default): every plant sample, at rate_hz; '
            'otherwise it must divide rate_hz (the output is every '
            '(rate_hz / sensors.rate_hz)-th plant sample)', read_only=True,
            low=0.0, high=20000.0))
        self.sensor_rate_hz = given_rate_hz if given_rate_hz > 0.0 else self.rate_hz
        try:
            self.decimation = decimation(self.rate_hz, self.sensor_rate_hz)
        except ValueError as err:
            raise InvalidParameterValueException(
                'sensors.rate_hz', self.sensor_rate_hz,
                f'{err} (sensors.rate_hz is {self.sensor_rate_hz:g} Hz, rate_hz is '
                f'{self.rate_hz:g} Hz)') from err
        seed = int(declare(
            self, 'sensors.seed', 0, 'seed of the sensor noise (>= 0); the same seed gives '
            'the same readings', read_only=True, low=0))

        self.force_channels = self._channels('force', 'n', 'rod force', seed, FORCE_STREAMS)
        self.displacement_channels = self._channels('displacement', 'm', 'tip displacement',
                                                    seed, DISPLACEMENT_STREAMS)
        self.encoder_channels = self._channels('encoder', 'm', 'gantry encoder', seed,
                                               ENCODER_STREAMS)
        self.machine = declare_machine(self)
        self.marker_rate_hz = float(declare(
            self, 'markers.rate_hz', 30.0, 'rate of machine/markers in sim time [Hz] (0: '
            'none); at most rate_hz', read_only=True, low=0.0, high=self.rate_hz))
        trail = int(declare(
            self, 'markers.path_points', 300, 'tip positions kept in the tool_path marker',
            read_only=True, low=2, high=100000))
        self.kinematics = MachineKinematics(self.machine, self.machine.kinematics)
        self.trail = PathTrail(trail)

    def _channels(self, group: str, unit: str, what: str, seed: int,
                  streams: Sequence[int]) -> tuple[SensorChannel, ...]:
        """Declare ``sensors.<group>.*`` and build one channel per stream from them."""
        noise = declare(
            self, f'sensors.{group}.noise_std_{unit}', 0.0,
            f'standard deviation of the {what} sensors\' Gaussian noise [{unit}] (>= 0)',
            read_only=True, low=0.0)
        bias = declare(
            self, f'sensors.{group}.bias_{unit}', 0.0,
            f'constant offset of the {what} sensors\' readings [{unit}] (finite)',
            read_only=True)
        resolution = declare(
            self, f'sensors.{group}.resolution_{unit}', 0.0,
            f'quantization step of the {what} sensors [{unit}] (>= 0; 0 = ideal)',
            read_only=True, low=0.0)
        return tuple(SensorChannel(noise, bias, resolution, seed, s) for s in streams)

    # -- callbacks ---------------------------------------------------------------------------

    def _output_step(self, stamp: int) -> bool:
        return step_of(stamp, self.rate_hz) % self.decimation == 0

    def _on_joint_states(self, msg: Any) -> None:
        self._inputs += 1
        stamp = stamp_ns(msg.header.stamp)
        try:  # every field is checked, though only the rod efforts and gantry positions
            mode = self.machine.kinematics
            positions = read_joint_values(msg.name, msg.position,
                                          'joint_states.position', mode)
            read_joint_values(msg.name, msg.velocity, 'joint_states.velocity', mode)
            efforts = read_joint_values(msg.name, msg.effort, 'joint_states.effort',
                                        mode)
            self._joint_gate.check(stamp)
        except BadMessage as err:
            self.diagnostics.drop('bad_joint_states', err)
            return
        self._joint_gate.accept(stamp)
        self.diagnostics.stamp = stamp
        if not self._output_step(stamp):
            return
        for value, channel, codec, pub in zip(efforts[2:], self.force_channels,
                                              self._wrench_cdrs, self._wrench_pubs, strict=True):
            pub.publish(codec.encode(stamp, wrench_values((0.0, 0.0, channel.read(value)))))
        self.diagnostics.count('published_wrenches', len(self._wrench_pubs))
        self._encoder_pub.publish(self._encoder_cdr.encode(stamp, [
            channel.read(value)
            for value, channel in zip(positions[:2], self.encoder_channels, strict=True)]))
        self.diagnostics.count('published_encoders')
        if self._marker_step(stamp):
            self._publish_markers(stamp, positions)
        if not self._started:
            self._started = True
            self._status('OK', 'measuring')

    def _on_tip_state(self, msg: Any) -> None:
        self._inputs += 1
        stamp = stamp_ns(msg.header.stamp)
        p = msg.pose.position
        point = (float(p.x), float(p.y), float(p.z))
        try:
            if not all(map(math.isfinite, point)):
                raise BadMessage(f'tip/state: non-finite point {list(point)}')
            self._state_gate.check(stamp)
        except BadMessage as err:
            self.diagnostics.drop('bad_tip_state', err)
            return
        self._state_gate.accept(stamp)
        refs = self._references
        while refs:
            first = next(iter(refs))
            if first >= stamp:
                break
            del refs[first]
        reference = refs.pop(stamp, None)
        if not self._output_step(stamp):
            return
        if reference is None:
            # its reference is late (the reference chain is behind): wait for it, so that
            # the output never depends on the machine's load
            self._pending[stamp] = point
            if len(self._pending) > MAX_BUFFERED_REFERENCES:
                del self._pending[next(iter(self._pending))]
                self._missing()
            return
        self._publish_displacement(stamp, point, reference)

    def _on_tip_reference(self, msg: Any) -> None:
        self._inputs += 1
        stamp = stamp_ns(msg.header.stamp)
        try:
            reference = _reference_point(msg.joint_names, msg.points)
            self._reference_gate.check(stamp)
        except BadMessage as err:
            self.diagnostics.drop('bad_tip_reference', err)
            return
        self._reference_gate.accept(stamp)
        if stamp <= self._state_gate.last:  # its state has come already
            point = self._pending.pop(stamp, None)
            if point is not None:
                # states are answered in stamp order: references come in stamp order
                for older in [k for k in self._pending if k < stamp]:
                    del self._pending[older]
                    self._missing()
                self._publish_displacement(stamp, point, reference)
            elif self._output_step(stamp):
                self.diagnostics.count('discarded_late_references')
            return
        refs = self._references
        refs[stamp] = reference
        if len(refs) > MAX_BUFFERED_REFERENCES:
            del refs[next(iter(refs))]
            self.diagnostics.count('discarded_reference_overflow')

    def _status(self, level: str, message: str) -> None:
        """Set the diagnostics' level and message, and log the change.

        Not ``Diagnostics.set``: it logs every level from one call site, and rclpy's logger
        refuses a second severity from the same call site (ValueError).
        """
        diag = self.diagnostics
        if (level, message) == (diag.level, diag.message):
            return
        diag.level, diag.message = level, message
        log = self.get_logger()
        if level == 'OK':
            log.info(message)
        else:
            log.warning(message)

    def drain(self, spin: Callable[[float], None], quiet_s: float = DRAIN_QUIET_S,
              limit_s: float = DRAIN_LIMIT_S) -> int:
        """After a stop signal (run_node): measure what is still queued, until no input has
        come for ``quiet_s`` [s] (at most ``limit_s``). A sensor node behind the plant
        (niced, or stalled) would otherwise stop with readings never published.

        Returns:
            The inputs taken while draining.
        """
        start = time.monotonic()
        first = last = self._inputs
        quiet_since = start
        while time.monotonic() - start < limit_s:
            spin(0.05)
            now = time.monotonic()
            if self._inputs != last:
                last, quiet_since = self._inputs, now
            elif now - quiet_since >= min(quiet_s, DRAIN_GONE_QUIET_S) and (
                    now - quiet_since >= quiet_s
                    or not has_publisher(self, ('joint_states', 'tip/state'))):
                break
        else:
            self.get_logger().warning(f'stopped after draining {limit_s:g} s with input '
                                      'still coming')
        return last - first

    # -- output ------------------------------------------------------------------------------

    def _marker_step(self, stamp: int) -> bool:
        """Whether step k (of ``stamp``) carries markers: k = 0 and where
        floor(k * markers.rate_hz / rate_hz) steps up (a fixed choice of steps, whatever
        the load)."""
        if self.marker_rate_hz <= 0.0:
            return False
        k = step_of(stamp, self.rate_hz)
        ratio = self.marker_rate_hz / self.rate_hz
        return k == 0 or math.floor(k * ratio) > math.floor((k - 1) * ratio)

    def _publish_markers(self, stamp: int, positions: Sequence[float]) -> None:
        """The machine's markers at the true joints ``positions``; a pose the forward
        kinematics cannot solve is counted (``unsolved_marker_poses``), not drawn."""
        try:
            geometry = machine_geometry(self.machine, positions, kinematics=self.kinematics)
        except (WorkspaceError, ValueError) as err:
            self.diagnostics.count('unsolved_marker_poses')
            self._status('WARN', f'machine/markers: no pose for joints {list(positions)}: '
                         f'{err}')
            return
        self.trail.append(geometry.tool_tip)
        self._marker_pub.publish(machine_markers(geometry, stamp, path_points=self.trail.points()))
        self.diagnostics.count('published_markers')

    def _missing(self) -> None:
        self.diagnostics.count('missing_reference')
        if self.diagnostics.level == 'OK':
            self._status('WARN', 'no tip/reference for some tip/state samples (no '
                         'displacement output for them)')

    def _publish_displacement(self, stamp: int, point: Point, reference: Point) -> None:
        cx, cy, cz = self.displacement_channels
        dx, dy, dz = point[0] - reference[0], point[1] - reference[1], point[2] - reference[2]
        self._disp_pub.publish(self._disp_cdr.encode(stamp, (cx.read(dx), cy.read(dy),
                                                             cz.read(dz))))
        self.diagnostics.count('published_displacements')
        if not self._started:
            self._started = True
            self._status('OK', 'measuring')


def _reference_point(names: Sequence[str], points: Sequence[Any]) -> Point:
    """The reference tip position [m] of a tip/reference message.

    Raises:
        BadMessage: no ``tool_tip`` joint, no point or transform for it, or a
            non-finite translation.
    """
    try:
        index = list(names).index(TIP_JOINT)
    except ValueError as err:
        raise BadMessage(f'tip/reference: joint_names {list(names)} lack '
                         f'{TIP_JOINT!r}') from err
    if not points or len(points[0].transforms) <= index:
        raise BadMessage(f'tip/reference: no point with a transform for {TIP_JOINT!r}')
    t = points[0].transforms[index].translation
    point = (float(t.x), float(t.y), float(t.z))
    if not all(map(math.isfinite, point)):
        raise BadMessage(f'tip/reference: non-finite translation {list(point)}')
    return point


def main(args: Sequence[str] | None = None) -> int:
    """Run the sensor node until shutdown; exit code 2 on an invalid parameter."""
    return run_node(SensorNode, args)


if __name__ == '__main__':
    sys.exit(main())
