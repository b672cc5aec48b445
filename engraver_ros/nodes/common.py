"""Shared pieces of the nodes: topics, QoS, stamps, parameters, message checks, main()."""

from __future__ import annotations

import gc
import importlib
import math
import os
import signal
import sys
import textwrap
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from sensor_msgs.msg import JointState

from ..contract import (
    GANTRY_NAMES,
    JOINT_NAMES,
    NS_PER_S,
    ROD_NAMES,
    BadMessage,
    read_joint_values,
    stamp_ns,
    step_of,
    step_stamp,
)
from ..core import ConfigError, MachineParams
from ..core.parameter_files import (
    GRAPH_PARAMETERS,
    NODE_PARAMETERS,
    owns,
    read_parameter_file,
)
from ..core.params import KINEMATICS_MODES, MACHINE_NAMESPACE, check_machine_complete

__all__ = [
    'ACK_WAIT_S',
    'DATA_QOS',
    'GANTRY_NAMES',
    'JOINT_NAMES',
    'JOIN_QOS',
    'LIVE_DATA_QOS',
    'LIVE_QOS',
    'LIVE_TOPICS',
    'LOCKSTEP_QOS',
    'MODES',
    'READER_QOS',
    'REALTIME_QOS',
    'REFERENCE_QOS',
    'ROD_NAMES',
    'STOP_POLL_S',
    'TOPIC_TYPES',
    'BadMessage',
    'Diagnostics',
    'ReadersGate',
    'StampGate',
    'StopRequest',
    'check_overrides',
    'check_parameter_update',
    'check_params_files',
    'control_qos',
    'declare',
    'declare_machine',
    'declare_rate_and_mode',
    'declare_stamp_window',
    'declare_typed_section',
    'joint_state',
    'message_type',
    'params_files',
    'qos_events',
    'read_joint_values',
    'readers_matched',
    'run_node',
    'run_nodes',
    'serve_deadline',
    'set_stamp',
    'stamp_ns',
    'step_of',
    'step_stamp',
    'subscribe_decoded',
    'subscriber_nodes',
    'to_time',
    'wait_acknowledged',
]

#: Run modes: the plant owns sim time and waits for each command, or steps on a wall timer.
MODES = ('lockstep', 'realtime')

#: Every topic of the graph (relative names resolve in the nodes' namespace) and its type.
TOPIC_TYPES: dict[str, str] = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    'tip/reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    'joint_reference': 'trajectory_msgs/msg/JointTrajectory',
    'joint_states': 'sensor_msgs/msg/JointState',
    'rod_forces/command': 'sensor_msgs/msg/JointState',
    'rod_forces/received': 'sensor_msgs/msg/JointState',
    'tip/state': 'geometry_msgs/msg/PoseStamped',
    'disturbance/wrench': 'geometry_msgs/msg/WrenchStamped',
    'disturbance/applied': 'geometry_msgs/msg/WrenchStamped',
    'cutting/force': 'geometry_msgs/msg/WrenchStamped',
    'sensors/rod_1/wrench': 'geometry_msgs/msg/WrenchStamped',
    'sensors/rod_2/wrench': 'geometry_msgs/msg/WrenchStamped',
    'sensors/rod_3/wrench': 'geometry_msgs/msg/WrenchStamped',
    'sensors/tip_displacement': 'geometry_msgs/msg/Vector3Stamped',
    'sensors/gantry_encoders': 'sensor_msgs/msg/JointState',
    'machine/markers': 'visualization_msgs/msg/MarkerArray',
    'workpiece/markers': 'visualization_msgs/msg/MarkerArray',
    'nc/status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/rosout': 'rcl_interfaces/msg/Log',
}

#: Data streams: reliable, deep enough that a reader may lag seconds at 1 kHz and lose
#: nothing, and kept by the writer for readers that match late (a recorder whose discovery
#: of one writer finishes after the first samples still gets them).
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Writers whose readers are all matched before the first sample (the writer waits for
#: them: ``wait_for_readers``): reliable and deep for resends to a reader that lags, but
#: volatile, so that a reader that comes later (``ros2 topic echo``) gets the current
#: samples, not seconds-old history. nc/status and the rod force commands.
LIVE_DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
#: The topics the graph writes with LIVE_DATA_QOS (their readers ask volatile).
LIVE_TOPICS = ('nc/status', 'rod_forces/command', 'rod_forces/received')

#: History depth of every reader: deep enough that a flood from another writer (10,000
#: samples in a second) cannot push the graph's own samples out of a reader that lags.
#: KEEP_LAST, not KEEP_ALL: rmw_fastrtps caps a KEEP_ALL reader at 5,000 samples and
#: refuses the rest, which then come only by slow reliable resends; here a recorder lost
#: the last quarter of two topics that way (ros2/rmw#385). Memory grows only as used.
READER_DEPTH = 100_000

#: Readers of the data and reference streams, transient local, to get what was published
#: before they matched.
READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Readers on the control path (controller's states, plant's commands): live data only.
LIVE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

#: The same readers in realtime: the latest sample only (an older one is of no use).
REALTIME_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


#: Lockstep readers on the control path: live samples, a queue deep enough that a flood
#: from a second writer cannot push the plant's sample out (READER_DEPTH).
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)

#: A controller that joins (or rejoins) a running lockstep graph: the newest state the
#: plant published, from its writer's history (the plant waits for its answer).
JOIN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def control_qos(mode: str) -> QoSProfile:
    """QoS of the control path's readers: every sample in lockstep, the latest in realtime."""
    return REALTIME_QOS if mode == 'realtime' else LOCKSTEP_QOS


#: References are produced ahead of the plant: keep them for late joiners too.
REFERENCE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)

# -- time ------------------------------------------------------------------------------------

def to_time(stamp: int) -> Time:
    """builtin_interfaces/Time of ``stamp`` [ns]."""
    return Time(sec=stamp // NS_PER_S, nanosec=stamp % NS_PER_S)


# -- messages --------------------------------------------------------------------------------

class StampGate:
    """Which stamps a reader accepts: on the step grid, newer than the last accepted one,
    and at most ``window_s`` of sim time after it.

    A message outside is dropped without changing the reader's state: a stray stamp (one
    far in the future, a stale one, one between steps) can neither end control nor move
    the reader's notion of time. The first stamp is bounded by ``first_max_ns`` when set.
    """

    def __init__(self, topic: str, rate_hz: float, window_s: float,
                 first_max_ns: int | None = None) -> None:
        self.topic = topic
        self.rate_hz = rate_hz
        self.window_ns = round(window_s * NS_PER_S)
        self.first_max_ns = first_max_ns
        #: the newest accepted stamp [ns] (-1: none yet)
        self.last = -1

    def check(self, stamp: int, newest: int | None = None) -> None:
        """Raise BadMessage (reason off_grid, old_stamp or out_of_window) for a stamp that
        must be dropped; ``newest``: the stamp the window counts from (default: the last)."""
        if stamp < 0 or step_stamp(step_of(stamp, self.rate_hz), self.rate_hz) != stamp:
            raise BadMessage(f'{self.topic} stamp {stamp} ns is not on the '
                             f'{self.rate_hz:g} Hz step grid', 'off_grid')
        if stamp <= self.last:
            raise BadMessage(f'{self.topic} stamp {stamp} ns is not after {self.last} ns',
                             'old_stamp')
        base = self.last if newest is None else newest
        limit = base + self.window_ns if base >= 0 else self.first_max_ns
        if limit is not None and stamp > limit:
            raise BadMessage(f'{self.topic} stamp {stamp} ns is beyond the window: '
                             f'{self.window_ns * 1e-9:g} s after {max(base, 0)} ns',
                             'out_of_window')

    def accept(self, stamp: int) -> None:
        """Record ``stamp`` as the newest accepted."""
        self.last = stamp


def set_stamp(header: Any, stamp: int) -> None:
    """Stamp a message header with ``stamp`` [ns], in place."""
    header.stamp.sec = stamp // NS_PER_S
    header.stamp.nanosec = stamp % NS_PER_S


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




#: What a publisher must change when a graph reader refuses its QoS, by policy.
_QOS_FIX = {
    'durability': 'publish it transient local (DurabilityPolicy.TRANSIENT_LOCAL, depth '
                  '10000), as the graph\'s own writer of this topic does',
    'reliability': 'publish it reliable (ReliabilityPolicy.RELIABLE)',
}


def qos_events(node: Node, topic: str, pending: Callable[[], bool] | None = None) -> Any:
    """Event callbacks of a subscription that report a QoS mismatch loudly: the node's
    Diagnostics (``node.diagnostics``, when it has one by then) counts
    ``incompatible_qos`` and goes to ERROR naming the topic and the policy, so that
    /diagnostics, the bag and bringup show it (rclpy alone only logs a warning). A writer
    that offers less than the reader asks (volatile against transient local, best effort
    against reliable) never delivers to it. ``pending()`` true: the node adapts to it
    (the recorder, to a topic's first publishers), nothing is reported."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSPolicyKind

    def on_incompatible(info: Any) -> None:
        if pending is not None and pending():
            return
        try:
            policy = QoSPolicyKind(info.last_policy_kind).name.lower()
        except ValueError:
            policy = str(info.last_policy_kind)
        diagnostics = getattr(node, 'diagnostics', None)
        if isinstance(diagnostics, Diagnostics):
            diagnostics.count('incompatible_qos')
            text = (f'incompatible QoS on {topic}: a publisher offers less {policy} than '
                    f'this reader requests; it is not received ({info.total_count} '
                    f'publisher(s) so far); {_QOS_FIX.get(policy, "match its QoS")}')
            diagnostics.set('ERROR', text)
            key = f'first incompatible_qos {topic}'
            if key not in diagnostics.values:  # bringup prints it at once
                diagnostics.values[key] = text
                diagnostics.publish()

    return SubscriptionEventCallbacks(incompatible_qos=on_incompatible)


def subscribe_decoded(node: Node, topic: str, callback: Callable[[Any], None], qos: QoSProfile,
                      on_bad: Callable[[str, BadMessage], None],
                      forward: Publisher | None = None) -> Any:
    """Subscribe to ``topic`` (a key of TOPIC_TYPES) and decode each message with rosbags.

    The message arrives as CDR bytes (``raw=True``) and rosbags' generated deserializer
    turns it into a dataclass with the message's field names: about half the cost of
    rclpy's conversion to its Python message classes for nested types (measured 26 + 25 us
    against 104 us for a MultiDOFJointTrajectory). Float arrays arrive as numpy arrays.
    Bytes that do not decode are passed to ``on_bad('undecodable', error)``. ``forward``:
    a writer that publishes every message's bytes as received, accepted or not (after the
    callback).
    """
    msgtype = TOPIC_TYPES[topic]
    from ..bag import typestore  # rosbags: imported where a node first reads

    deserialize = typestore().deserialize_cdr
    found = getattr(node, 'diagnostics', None)
    diagnostics: Diagnostics | None = found if isinstance(found, Diagnostics) else None

    def on_raw(raw: bytes) -> None:
        try:
            msg = deserialize(raw, msgtype)
        except Exception as err:  # rosbags raises assorted errors for truncated bytes
            if diagnostics is not None:
                diagnostics.receiving = (topic, None)
            on_bad('undecodable', BadMessage(f'{topic}: cannot decode {msgtype}: {err}'))
        else:
            if diagnostics is not None:  # a refusal names the topic and the message's stamp
                diagnostics.receiving = (topic, msg)
            callback(msg)
        if forward is not None:  # after the callback: off the critical path
            forward.publish(raw)

    return node.create_subscription(message_type(msgtype), topic, on_raw, qos, raw=True,
                                    event_callbacks=qos_events(node, topic))


def message_type(msgtype: str) -> Any:
    """The rclpy Python class of a ROS message type written ``pkg/msg/Type``.

    Raises:
        ValueError: The type is malformed or its package is not installed.
    """
    package, kind, name = [*msgtype.split('/'), '', '', ''][:3]
    if kind != 'msg' or not package or not name:
        raise ValueError(f'message type {msgtype!r} is not of the form pkg/msg/Type')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f'message type {msgtype} is not installed') from err


class Diagnostics:
    """Counters and values of one node, published on /diagnostics as one DiagnosticStatus."""

    #: Shortest wall time between two log lines of throttled status messages [s].
    LOG_PERIOD_S: ClassVar[float] = 1.0
    #: Shortest wall time between two log lines of refusals of one counter [s].
    REFUSAL_LOG_S: ClassVar[float] = 1.0

    LEVELS: ClassVar[dict[str, int]] = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
              'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}

    def __init__(self, node: Node, period_s: float = 0.5,
                 refresh: Callable[[], None] | None = None) -> None:
        """Publish every ``period_s`` (wall); ``refresh`` updates the values just before."""
        self.node = node
        self.refresh = refresh
        self.name = f'engraver_ros: {node.get_fully_qualified_name()}'
        self.level = 'OK'
        self.message = 'starting'
        self.counters: dict[str, int] = {}
        self.values: dict[str, str] = {}
        self.publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # wall (steady) time: a status must go on when sim time stops (end of a run)
        self.timer = node.create_timer(period_s, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.stamp = 0
        self._logged_at = -math.inf
        #: counter -> wall time [s] its refusal was last logged
        self.refusals: dict[str, float] = {}
        #: the topic and message being received (set by subscribe_decoded), for the
        #: explanation of a refusal
        self.receiving: tuple[str, Any] = ('', None)

    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` to counter ``key``."""
        self.counters[key] = self.counters.get(key, 0) + n

    def set(self, level: str, message: str, throttle: bool = False) -> None:
        """Set the status level (OK, WARN, ERROR, STALE) and message, and log a change.

        A change of level or message is logged when it happens; ``throttle``: a message
        that names the step or a wait's length, new at every step, is logged at most once
        per LOG_PERIOD_S at the same level.
        """
        now = time.monotonic()
        if level != self.level or (message != self.message and (
                not throttle or now - self._logged_at >= self.LOG_PERIOD_S)):
            self._logged_at = now
            # rclpy's logger wants one severity per call site: one call per level.
            log = self.node.get_logger()
            if level == 'ERROR':
                log.error(message)
            elif level in ('WARN', 'STALE'):
                log.warning(message)
            else:
                log.info(message)
        self.level, self.message = level, message

    def drop(self, reason: str, err: Exception) -> None:
        """Count a refused message under ``dropped_<reason>`` (with a BadMessage's own
        reason appended) and explain it: the first of each counter at once, as an ERROR
        line and in the values on /diagnostics (``first <counter>``: topic, its
        publishers, stamp and why), published now; later ones at most once per
        REFUSAL_LOG_S, with their count. What is refused changes nothing else."""
        own = getattr(err, 'reason', '')
        key = f'dropped_{reason}_{own}' if own else f'dropped_{reason}'
        self.count(key)
        now = time.monotonic()
        log = self.node.get_logger()
        if key not in self.refusals:
            text = self._describe_refusal(err)
            self.refusals[key] = now
            self.values[f'first {key}'] = text
            log.error(f'refused {text} (counted as {key})')
            self.publish()
        elif now - self.refusals[key] >= self.REFUSAL_LOG_S:
            self.refusals[key] = now
            log.warning(f'{self.counters[key]} messages refused so far ({key}); the latest: '
                        f'{err}')

    def _describe_refusal(self, err: Exception) -> str:
        """The topic being received, who publishes it, the message's stamp, and why."""
        topic, msg = self.receiving
        if not topic:
            return str(err)
        try:
            nodes = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                            for i in self.node.get_publishers_info_by_topic(
                                self.node.resolve_topic_name(topic))})
        except Exception:  # graph queries fail once the context is shut down
            nodes = []
        source = (f'from {nodes[0]}' if len(nodes) == 1 else
                  f'from one of {", ".join(nodes)}' if nodes else 'from a publisher no '
                  'longer on the graph')
        header = getattr(msg, 'header', None)
        stamp = getattr(header, 'stamp', None) or getattr(msg, 'clock', None)
        when = ('' if stamp is None else
                f' stamped {stamp_ns(stamp) * 1e-9:.4f} s ({stamp_ns(stamp)} ns)')
        return f'{topic} {source}{when}: {err}'

    def publish(self) -> None:
        """Publish the status now (also called by the node's timer)."""
        if self.refresh is not None:
            self.refresh()
        status = DiagnosticStatus(level=self.LEVELS[self.level], name=self.name,
                                  message=self.message,
                                  hardware_id=self.node.get_name())
        items = {**{k: str(v) for k, v in sorted(self.counters.items())}, **self.values}
        status.values = [KeyValue(key=k, value=v) for k, v in items.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = to_time(self.stamp)
        self.publisher.publish(msg)


# -- parameters ------------------------------------------------------------------------------

def declare(node: Node, name: str, default: Any, description: str, *,
            read_only: bool = False, low: float | None = None, high: float | None = None,
            choices: Sequence[str] | None = None) -> Any:
    """Declare a parameter with a descriptor (description, range, read-only) and return it.

    The range goes into the descriptor's ``floating_point_range`` / ``integer_range`` for
    scalars and for double and integer arrays alike (``ros2 param describe`` shows it);
    for arrays it applies to every element and is also written into
    ``additional_constraints``. rclpy 7.1.6 enforces a descriptor's range for scalars
    only (``Node._apply_descriptor`` skips arrays), so arrays and ``choices`` are checked
    here at declaration and, at run time, by :func:`check_parameter_update`, which the
    first call installs as an on-set callback of the node.

    Raises:
        rclpy.exceptions.ParameterException: the override's type or value is invalid.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    constraints = []
    if choices:
        constraints.append(f'one of: {", ".join(choices)}')
    is_array = isinstance(default, (list, tuple)) and len(default) > 0
    sample = default[0] if is_array else default
    numeric = isinstance(sample, (int, float)) and not isinstance(sample, bool)
    if numeric and (low is not None or high is not None):
        lo = -math.inf if low is None else low
        hi = math.inf if high is None else high
        if isinstance(sample, int):
            descriptor.integer_range = [IntegerRange(from_value=int(lo) if math.isfinite(lo)
                                                     else -(2 ** 62),
                                                     to_value=int(hi) if math.isfinite(hi)
                                                     else 2 ** 62, step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=lo if math.isfinite(lo) else -sys.float_info.max,
                to_value=hi if math.isfinite(hi) else sys.float_info.max, step=0.0)]
        if is_array:
            constraints.append(f'each element in [{lo:g}, {hi:g}]')
    if constraints:
        descriptor.additional_constraints = '; '.join(constraints)
    if not getattr(node, '_engraver_update_check', False):
        node.add_on_set_parameters_callback(lambda params: check_parameter_update(node, params))
        node._engraver_update_check = True  # type: ignore[attr-defined]
    value = node.declare_parameter(name, default, descriptor).value
    reason = check_value(value, low, high, choices)
    if reason is not None:
        raise InvalidParameterValueException(name, value, reason)
    return value


def check_parameter_update(node: Node, params: Sequence[Any]) -> SetParametersResult:
    """On-set callback of every node: what rclpy does not check for a run-time change.

    Refuses a non-finite double (scalar or element), an array element outside the
    descriptor's range, and a string outside the choices of ``additional_constraints``.
    The reason names the parameter. (Read-only parameters and scalar ranges are refused by
    rclpy itself, before this runs.)
    """
    for p in params:
        try:
            descriptor = node.describe_parameter(p.name)
        except ParameterException:
            continue
        value = p.value
        values = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
        low = high = None
        if descriptor.floating_point_range:
            low = descriptor.floating_point_range[0].from_value
            high = descriptor.floating_point_range[0].to_value
        elif descriptor.integer_range:
            low = descriptor.integer_range[0].from_value
            high = descriptor.integer_range[0].to_value
        choices = None
        text = descriptor.additional_constraints
        if text.startswith('one of: '):
            choices = tuple(text[len('one of: '):].split('; ')[0].split(', '))
        reason = check_value(values if isinstance(value, (list, tuple, np.ndarray)) else value,
                             low, high, choices)
        if reason is not None:
            return SetParametersResult(successful=False, reason=f'{p.name} {reason}')
    return SetParametersResult(successful=True)


def check_value(value: Any, low: float | None, high: float | None,
                choices: Sequence[str] | None) -> str | None:
    """Why ``value`` is outside the range or choices, or None when it is valid."""
    if choices is not None and value not in choices:
        return f'must be one of {", ".join(choices)}, got {value!r}'
    values = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            return f'must be finite, got {value!r}'
        if low is not None and isinstance(v, (int, float)) and v < low:
            return f'must be >= {low}, got {value!r}'
        if high is not None and isinstance(v, (int, float)) and v > high:
            return f'must be <= {high}, got {value!r}'
    return None


def declare_typed_section(node: Node, prefix: str, table: Mapping[str, tuple[Any, str]],
                          args: Mapping[str, Sequence[str]],
                          extra: Sequence[str] = ()) -> dict[str, Any]:
    """Declare ``<prefix>.<name>`` for every row of ``table`` (read-only); return the spec.

    Args:
        table: name -> (default, description); it must have a ``type`` row.
        args: type -> the names that type takes.
        extra: names passed on whatever the type.

    Returns:
        ``{'type': ..., <that type's arguments and the extras>}``, for the core's factory.
    """
    values = {name: declare(node, f'{prefix}.{name}', default, text, read_only=True,
                            choices=tuple(args) if name == 'type' else None)
              for name, (default, text) in table.items()}
    kind = values['type']
    return {'type': kind, **{n: values[n] for n in (*args[kind], *extra)}}


def declare_machine(node: Node) -> MachineParams:
    """Declare every ``machine.*`` parameter (read-only) and build the machine from them.

    Raises:
        ConfigError: the values do not make a valid machine (the message names the field).
    """
    defaults = MachineParams().as_parameters()
    values = {name: declare(node, f'{MACHINE_NAMESPACE}.{name}', default,
                            MachineParams.field_doc(name), read_only=True,
                            choices=KINEMATICS_MODES if name == 'kinematics' else None)
              for name, default in defaults.items()}
    # the parameter files are the machine: a key missing from them is an error, never the
    # dataclass default (declaring with a default only gives the descriptor its type)
    given = {name: v for name, v in values.items()
             if f'{MACHINE_NAMESPACE}.{name}' in node._parameter_overrides}
    check_machine_complete(given, 'parameters')
    return MachineParams.from_mapping(values, source='parameters')


def check_overrides(node: Node) -> None:
    """Refuse overrides (parameter files, ``-p``, ``parameter_overrides``) this node ignores.

    rclpy drops an override of a parameter the node never declares without a word. Call
    this once every parameter is declared: an undeclared override is an error if it lies in
    a namespace the node owns fully, or if no node of the graph declares it
    (``core.parameter_files``: OWNED_NAMESPACES, NODE_PARAMETERS). A key of another node
    (``lead_steps`` in a ``/**`` section reaching the controller) is that node's.

    Raises:
        ConfigError: the first such override, named.
    """
    name = node.get_name()
    for key in sorted(node._parameter_overrides):
        if node.has_parameter(key):
            continue
        if owns(name, key) or key not in GRAPH_PARAMETERS:
            whose = (f'{name} declares no such parameter' if owns(name, key)
                     else 'no node of the graph declares it')
            raise ConfigError(f'unknown parameter {key} ({whose})')


def check_params_files(argv: Sequence[str]) -> None:
    """Check every ``--params-file`` of a node's command line before rclpy reads it.

    rclpy.init turns a missing file or a YAML error into a 16-line RCLError; this gives
    one line naming the file (and line) instead, and applies the graph's strictness to
    the file's keys (``core.parameter_files.read_parameter_file``: a key no node declares,
    or one the section's node does not, a null value, a mixed-type array).

    A ``-p name:=value`` (``--param``; ``node:name:=value`` for one node) is checked
    the same way: its name must be a parameter of some node of the graph (of that node).

    Raises:
        ConfigError: the first bad file or ``-p`` name; the message starts with
            ``<file>[:<line>]:`` or names the argument.
    """
    for path in params_files(argv):
        read_parameter_file(path)
    args = list(argv)
    for i, arg in enumerate(args[:-1]):
        if arg not in ('-p', '--param') or ':=' not in args[i + 1]:
            continue
        target, _, name = args[i + 1].split(':=', 1)[0].rpartition(':')
        node = target.rstrip('/').rsplit('/', 1)[-1] if target else ''
        known = NODE_PARAMETERS.get(node, GRAPH_PARAMETERS)
        if name not in known:
            whose = f'node {node} has no such parameter' if node in NODE_PARAMETERS \
                else 'no node of the graph declares it'
            raise ConfigError(f'{arg} {args[i + 1]}: unknown parameter {name} ({whose})')




def declare_rate_and_mode(node: Node) -> tuple[float, str]:
    """Declare the loop rate [Hz] and the run mode, shared by every node of a graph."""
    rate = declare(node, 'rate_hz', 1000.0, 'loop rate of the plant and controller [Hz]',
                   read_only=True, low=1.0, high=20000.0)
    mode = declare(node, 'mode', 'lockstep', 'lockstep: the plant waits for each command; '
                   'realtime: the plant steps on a wall timer', read_only=True, choices=MODES)
    return float(rate), str(mode)


def declare_stamp_window(node: Node) -> float:
    """Declare ``stamp_window_s``: how far past the newest accepted stamp a message may be."""
    return float(declare(node, 'stamp_window_s', 1.0, 'largest step of sim time from the '
                         'newest accepted stamp to the next; a message stamped beyond it is '
                         'dropped and counted [s]', read_only=True, low=1e-6, high=1e6))


# -- main ------------------------------------------------------------------------------------

def params_files(args: Sequence[str]) -> list[str]:
    """The files named after each ``--params-file`` in ``args``."""
    return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == '--params-file']


def serve_deadline(node: Node, idle_s: float = 0.5) -> float:
    """Run a node's own wall-clock schedule, if it has one; return how long to wait [s].

    A node may keep ``deadline`` (``time.monotonic()`` seconds, or None) and
    ``on_deadline()``: this calls ``on_deadline()`` once the deadline has passed and
    returns the time left until the next one (at most ``idle_s``), for the executor to
    serve callbacks meanwhile. Measured here at 1 kHz: 17 us p99 lateness when idle,
    against 0.2-0.7 ms p99 period jitter of an rclpy timer under the EventsExecutor.
    """
    deadline = getattr(node, 'deadline', None)
    if deadline is not None and deadline <= time.monotonic():
        node.on_deadline()  # type: ignore[attr-defined]
        deadline = getattr(node, 'deadline', None)
    if deadline is None:
        return idle_s
    return min(idle_s, max(0.0, deadline - time.monotonic()))


#: Longest time the executor waits between two looks at the stop request when idle [s].
STOP_POLL_S = 0.1

#: Longest wait of a stopping node for its readers to acknowledge what it published [s]:
#: a lagging recorder (niced, behind by a second of a 1 kHz run) must get everything; the
#: wait ends as soon as every reader has it (readers that stop at the same moment never
#: acknowledge, and then it costs this long once).
ACK_WAIT_S = 5.0


def readers_matched(node: Node, publishers: Iterable[Any], at_least: int = 0) -> bool:
    """Whether each of ``publishers`` has matched ``at_least`` readers and every reader
    of its topic the graph knows of that its QoS can serve: what it publishes from now on
    reaches them all, history or not (eProsima/Fast-DDS#3822: a transient-local writer's
    history does not always reach a reader that matches late)."""
    for publisher in publishers:
        matched = publisher.get_subscription_count()
        if matched < at_least:
            return False
        offered = publisher.qos_profile
        try:
            known = sum(1 for info in node.get_subscriptions_info_by_topic(
                publisher.topic_name) if _serves(offered, info.qos_profile))
        except Exception:  # graph queries fail once the context is shut down
            return False
        if matched < known:
            return False
    return True


class ReadersGate:
    """Calls ``then()`` once, when each publisher has matched its readers
    (:func:`readers_matched` with its own minimum): at once if they have, else from a
    steady-clock timer polling every POLL_S. A writer that starts a stream keeps its
    first samples (or its start) behind it.

    Attributes:
        open: whether ``then()`` has run.
    """

    #: How often the readers are looked at until they have matched [s] (wall).
    POLL_S: ClassVar[float] = 0.02

    def __init__(self, node: Node, publishers: Sequence[tuple[Any, int]],
                 then: Callable[[], None]) -> None:
        """``publishers``: (publisher, the readers it must have matched at least)."""
        self.node, self.publishers, self.then = node, tuple(publishers), then
        self.open = False
        self._timer = node.create_timer(self.POLL_S, self.poll,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.poll()

    def poll(self) -> None:
        """Open, and call ``then()``, if every publisher has its readers."""
        if self.open or not all(readers_matched(self.node, (publisher,), at_least)
                                for publisher, at_least in self.publishers):
            return
        self.open = True
        self._timer.cancel()
        self.then()


def subscriber_nodes(node: Node, topic: str) -> int:
    """How many nodes of the graph (other than ``node``) subscribe to ``topic``."""
    try:
        infos = node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))
    except Exception:  # graph queries fail once the context is shut down
        return 0
    me = (node.get_namespace(), node.get_name())
    return len({(i.node_namespace, i.node_name) for i in infos} - {me})


def _serves(offered: QoSProfile, requested: QoSProfile) -> bool:
    """Whether a writer offering ``offered`` matches a reader requesting ``requested``."""
    if requested.durability == DurabilityPolicy.TRANSIENT_LOCAL \
            and offered.durability != DurabilityPolicy.TRANSIENT_LOCAL:
        return False
    return not (requested.reliability == ReliabilityPolicy.RELIABLE
                and offered.reliability != ReliabilityPolicy.RELIABLE)


def has_publisher(node: Node, topics: Iterable[str]) -> bool:
    """Whether any of ``topics`` has a publisher on the graph now (False once the
    context is shut down, when graph queries fail): a draining node's test for writers
    that may still send."""
    try:
        return any(node.count_publishers(topic) for topic in topics)
    except Exception:  # graph queries fail once the context is shut down
        return False


def wait_acknowledged(node: Node, timeout_s: float = ACK_WAIT_S,
                      status: bool = False) -> list[str]:
    """Wait until the reliable readers have received what ``node`` published (bounded).

    A DDS writer that is destroyed drops the samples a reader has not acknowledged yet
    (a lagging recorder's): a stopping node waits for them first, so the recorder's
    drain finds them in its own queues. The data topics only, unless ``status``: then
    /diagnostics too, whose final sample carries what the node ran to the recorder (else a
    plant stopped while the recorder lags can leave the bag's last status short of its
    last steps). Reliable readers acknowledge on receipt, bringup's monitor included, whether
    or not they take the sample.
    A reader that does not take its samples (a KEEP_ALL queue full) or that stops at
    the same moment never acknowledges: hence the bound.

    Returns:
        The topics still unacknowledged after ``timeout_s`` in all.
    """
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    late = []
    for publisher in list(node.publishers):
        if publisher.topic_name in ('/rosout', '/parameter_events') or (
                publisher.topic_name == '/diagnostics' and not status):
            continue
        left = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
            late.append(publisher.topic_name)
    return late


class StopRequest:
    """SIGINT and SIGTERM turned into a request to stop, seen by run_node's loop.

    The handlers only note the first signal: no KeyboardInterrupt inside a callback, no
    context shut down under a publishing node, and a second Ctrl-C while the node
    finalizes (the recorder's metadata dump) is ignored.
    """

    def __init__(self) -> None:
        """Install the handlers of SIGINT and SIGTERM (main thread only)."""
        #: the first signal received, or None
        self.signum: int | None = None
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)

    #: called once, in the signal handler, at the first signal (the recorder notes its
    #: count of messages there); set by run_node from the node's ``on_stop_signal``
    hook: Callable[[], None] | None = None

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.signum is None:
            self.signum = signum
            if self.hook is not None:
                self.hook()

    def request(self) -> None:
        """Stop as on a signal, without one (a node whose run is over asked for it)."""
        if self.signum is None:
            self.signum = 0

    @property
    def requested(self) -> bool:
        """Whether a stop signal came (or :meth:`request` was called)."""
        return self.signum is not None


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None,
             events_executor: bool = True) -> int:
    """Initialize rclpy, build the node, spin until a stop signal; the body of every main().

    A parameter that is invalid (wrong type, out of range, unknown choice) or a machine
    description that is invalid ends the process with a one-line error naming the
    parameter and the parameter files, and exit code 2.

    SIGINT and SIGTERM (StopRequest; rclpy's own handlers are not installed) end the spin
    loop within STOP_POLL_S when idle; then the node's optional ``drain(spin)`` runs (the
    recorder reads until its subscriptions are quiet; ``spin(timeout_s)`` serves the
    executor), its optional ``close()``, and the node and rclpy are shut down: exit code 0,
    no traceback, in both modes. Signals after the first are ignored.
    """
    return run_nodes([make_node], args, events_executor)


def run_nodes(makers: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
              events_executor: bool = True) -> int:
    """:func:`run_node` for several nodes in one process, on one executor (composition).

    The nodes are built in order; after a stop signal each node's ``drain`` runs in order
    (so list a node after those it records: the recorder last), then every node's final
    /diagnostics, the acknowledgement waits, and each ``close()``, in order.
    """
    argv = list(sys.argv if args is None else args)
    ros_args = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    if {'-h', '--help'} & set(argv[1:ros_args]):
        print('\n\n'.join(node_help(m) for m in makers))
        return 0
    try:  # a missing or bad file: one line, not rclpy.init's RCLError
        check_params_files(argv)
    except ConfigError as err:
        print(f'{argv[0].rsplit("/", 1)[-1]}: error: {err}', file=sys.stderr)
        return 2
    stop = StopRequest()  # before rclpy.init: a signal during start-up stops as well
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    code = 0
    try:
        try:
            for make_node in makers:
                nodes.append(make_node())
                check_overrides(nodes[-1])
        except (ParameterException, ConfigError, ValueError) as err:
            files = params_files(argv)
            where = f' (parameter files: {", ".join(files)})' if files else ''
            print(f'{argv[0].rsplit("/", 1)[-1]}: error: {_describe(err)}{where}',
                  file=sys.stderr)
            return 2
        if events_executor:
            # About 5x the message throughput of SingleThreadedExecutor here (1.1k vs
            # 5.9k ping-pong round trips/s). Its spin() runs no timers in rclpy 7.1.x;
            # spin_until_future_complete() with a timeout does, and it stays in C++
            # between callbacks (spin_once() costs about 8 us more per message).
            from rclpy.experimental.events_executor import EventsExecutor
            executor: Any = EventsExecutor()
        else:
            executor = rclpy.executors.SingleThreadedExecutor()
        hooks: list[Callable[[], None]] = [
            h for h in (getattr(node, 'on_stop_signal', None) for node in nodes) if callable(h)]
        for node in nodes:
            executor.add_node(node)

        def on_stop() -> None:
            for hook in hooks:
                hook()

        stop.hook = on_stop if hooks else None
        # Everything built so far (rclpy, numpy, rosbags' type store, the node) lives as
        # long as the process: keep it out of the collector's full passes, which otherwise
        # stall a 1 kHz loop for tens of milliseconds.
        gc.collect()
        gc.freeze()
        never = Future()

        def spin(timeout_s: float) -> None:
            executor.spin_until_future_complete(never, timeout_sec=timeout_s)

        profile = _start_profile()
        while not stop.requested and rclpy.ok():
            spin(min(serve_deadline(node, idle_s=STOP_POLL_S) for node in nodes))
            if any(getattr(node, 'exit_requested', False) for node in nodes):
                stop.request()  # the node's run is over (the plant's exit_when_finished)
        if profile is not None:
            profile.disable()
            profile.dump_stats(str(Path(os.environ[PROFILE_ENV]) /
                                   f'{nodes[-1].get_name()}_{os.getpid()}.prof'))
        # a node that works off a backlog (the recorder, the sensors) drains it first, so
        # that what it publishes meanwhile is covered by the acknowledgement wait below
        for node in nodes:
            drain = getattr(node, 'drain', None)
            if stop.requested and callable(drain) and rclpy.ok():
                drain(spin)
        for node in nodes:
            final = getattr(node, 'diagnostics', None)
            if isinstance(final, Diagnostics) and rclpy.ok():
                # the final counters, for the recorder (it is stopped last); no spin after
                # it: callbacks served then would go on stepping past the final status (the
                # plant published 24 more states); wait_acknowledged below sees it delivered
                final.publish()
        for node in nodes:
            if stop.requested and rclpy.ok():
                late = wait_acknowledged(node, status=True)
                if late:
                    # a reader in a process stopping at the same moment never acknowledges
                    node.get_logger().info(f'not every reader acknowledged {", ".join(late)} '
                                           f'within {ACK_WAIT_S:g} s (readers that stopped at '
                                           'the same time never do)')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


#: Environment variable naming a folder: each node process profiles its spin loop there
#: (cProfile on the thread's CPU time, one ``<node>_<pid>.prof`` per process; a tool for
#: finding where a step's CPU goes, ``python -m pstats`` reads the files).
PROFILE_ENV = 'ENGRAVER_PROFILE_DIR'


def _start_profile() -> Any:
    """A running cProfile.Profile on thread CPU time if PROFILE_ENV is set, else None."""
    if not os.environ.get(PROFILE_ENV):
        return None
    import cProfile

    Path(os.environ[PROFILE_ENV]).mkdir(parents=True, exist_ok=True)
    profile = cProfile.Profile(time.thread_time)
    profile.enable()
    return profile


#: Which configuration files hold a namespace's parameters (their folder: config_dir()).
_FILES_OF = {
    'machine.': 'machine.yaml: the whole machine, every machine.* value (a file of only '
                'the values you change goes after it: --params-file machine.yaml '
                '--params-file yours.yaml)',
    'controller.': 'pd.yaml, pd_gravity.yaml or computed_torque.yaml: the law and its gains',
    'scenario.': 'paper_simulation.yaml, experiment_1kN.yaml or program.yaml: the '
                 'trajectory, disturbance and duration',
}


def node_help(make_node: Callable[[], Node]) -> str:
    """What a node's ``--help`` prints: what it does, its files and its parameters."""
    import functools
    import inspect

    while isinstance(make_node, functools.partial):
        make_node = make_node.func
    module = sys.modules.get(getattr(make_node, '__module__', ''), None)
    doc = (getattr(module, '__doc__', None) or '').strip()
    name = Path(inspect.getfile(make_node)).stem  # the module is the node's name
    params = sorted(NODE_PARAMETERS.get(name, ()))
    try:
        from ..paths import config_dir
        folder = str(config_dir())
    except FileNotFoundError as err:
        folder = str(err)
    lines = [f'usage: {name} [-h] [--ros-args [--params-file FILE]... [-p NAME:=VALUE]...]',
             '', doc, '', f'parameter files (in {folder}):']
    lines += [textwrap.fill(text, 88, initial_indent='  ', subsequent_indent='    ')
              for prefix, text in _FILES_OF.items() if any(p.startswith(prefix) for p in params)]
    if not any(p.startswith(tuple(_FILES_OF)) for p in params):
        lines.append('  none needed; every parameter has a default')
    lines += ['', 'parameters (docs/graph.md gives each one\'s meaning, unit and default):']
    groups: dict[str, list[str]] = {}
    for p in params:
        prefix = p.rsplit('.', 1)[0] + '.*' if '.' in p else ''
        groups.setdefault(prefix, []).append(p.rsplit('.', 1)[-1] if prefix else p)
    for prefix, names in groups.items():
        if prefix == 'machine.*':
            lines.append(f'  machine.*: {len(names)} values of the machine file')
        else:
            lines.append(textwrap.fill(f'{prefix + ": " if prefix else ""}{", ".join(names)}',
                                       88, initial_indent='  ', subsequent_indent='    '))
    return '\n'.join(lines)


def _describe(err: Exception) -> str:
    """One line for a start-up error; rclpy's parameter errors end with ': <name>'."""
    text = ' '.join(str(err).split())
    if isinstance(err, ParameterException):
        message, _, name = text.rpartition(': ')
        return f'parameter {name}: {message}'
    return text
