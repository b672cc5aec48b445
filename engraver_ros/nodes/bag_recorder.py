"""bag_recorder: records the graph's topics, as received, into a rosbag2 bag under bags/."""

from __future__ import annotations

import hashlib
import json
import struct
import sys
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

import engraver_ros

from .. import bag as bagfile
from ..contract import NS_PER_S, BadMessage, graph_typestore
from ..core.parameter_files import REPLACEABLE
from .custom_data import REPORTING_NODES, custom_data_of
from .diagnostics import Diagnostics
from .parameters import declare, declare_rate_and_mode, declare_stamp_window, params_files
from .qos import LIVE_QOS, LIVE_TOPICS, LOCKSTEP_QOS, READER_QOS, qos_events
from .readers import has_publisher
from .runner import WithHooks, run_node
from .stamps import StampGate
from .topics import TOPIC_TYPES, message_type

__all__ = ['SYSTEM_TOPICS', 'BagRecorder', 'main']


#: ROS system topics, read with the default QoS at depth 1000 (as rosbag2 does).
SYSTEM_TOPICS = frozenset({'/diagnostics', '/parameter_events', '/rosout'})

#: History depth of the system topics (an int is rclpy's default QoS at that depth).
SYSTEM_QOS_DEPTH = 1000
#: Topics a user publishes to by hand (volatile): read volatile to match them.
USER_TOPICS = frozenset({'disturbance/wrench'})


#: On a stop signal the recorder reads on until no data message (system topics aside)
#: came for DRAIN_QUIET_S [s] of wall time, or for DRAIN_LIMIT_S at most. Short: it is
#: only so once no data topic has a publisher left, whose every sample was acknowledged
#: (that is, is in this process's queues) before it went.
DRAIN_QUIET_S = 0.2
DRAIN_LIMIT_S = 10.0
#: The quiet time while a data topic still has a publisher [s]: longer than the period
#: (3 s) at which a Fast DDS reliable writer resends what a reader's full KEEP_ALL queue
#: refused (docs/graph.md, "Measured": a burst's commands came only so).
DRAIN_LIVE_QUIET_S = 3.5
#: Wall time between two looks of the drain at the subscriptions [s].
DRAIN_SPIN_S = 0.05


#: How often the recorder looks for the first publishers of a topic, to read it anew if
#: they offer less than it asks [s] (wall).
DISCOVERY_PERIOD_S = 0.05


def topic_qos(topic: str) -> QoSProfile | int:
    """The QoS the recorder asks of ``topic``'s writers at most (a depth: the default QoS at
    that depth); :func:`adapted_qos` lowers it to what the publishers offer."""
    if topic in SYSTEM_TOPICS:
        return SYSTEM_QOS_DEPTH
    if topic in USER_TOPICS:
        return LIVE_QOS  # written by users from a terminal: volatile writers
    if topic in LIVE_TOPICS:
        return LOCKSTEP_QOS  # volatile writers that wait for their readers
    return READER_QOS


def adapted_qos(base: QoSProfile, offered: Sequence[QoSProfile]) -> QoSProfile:
    """``base`` lowered to what every one of ``offered`` gives, as rosbag2 does: volatile
    unless every publisher is transient local, best effort unless every one is reliable
    (the depth stays: a lagging recorder still holds as many samples)."""
    durability, reliability = base.durability, base.reliability
    if any(q.durability != DurabilityPolicy.TRANSIENT_LOCAL for q in offered):
        durability = DurabilityPolicy.VOLATILE
    if any(q.reliability != ReliabilityPolicy.RELIABLE for q in offered):
        reliability = ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(history=base.history, depth=base.depth, durability=durability,
                      reliability=reliability)


def _qos_time(ns: int) -> QosTime:
    sec, nsec = divmod(int(ns), NS_PER_S)
    return QosTime(sec, nsec)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """rosbags' record of an rclpy QoS profile (the policies' values are rmw's in both)."""
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=_qos_time(profile.deadline.nanoseconds),
               lifespan=_qos_time(profile.lifespan.nanoseconds),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=_qos_time(
                   profile.liveliness_lease_duration.nanoseconds),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class BagRecorder(Node, WithHooks):
    """Subscribes raw to every topic of ``topics`` and writes the bytes into one bag.

    Each message is stamped with its receive time: with use_sim_time (as ``ros2 bag record
    --use-sim-time``) the newest /clock recorded, through a StampGate (a stray /clock, one
    far in the future or old, is recorded but does not move the stamps: counted
    ``dropped_clock_*``); wall time otherwise.
    """

    def __init__(self, *, process_args: Sequence[str] | None = None, **kwargs: Any) -> None:
        """Declare the parameters, open the bag and subscribe (long by design: the node's
        set-up in the ros2/examples order, each parameter beside what reads it).

        Args:
            process_args: Command line the parameter files are read from for the bag's
                metadata (default ``sys.argv``; the node's ``cli_args`` are added).
            **kwargs: Passed to rclpy's Node (context, parameter_overrides, ...).

        Raises:
            ValueError: A topic is unknown, ``run.gains_json`` is not JSON, ``bag_name``
                is not one path component, or the bag exists already (BagError).
            rclpy.exceptions.ParameterException: A parameter's type or value is invalid.
        """
        super().__init__('bag_recorder', **kwargs)
        output_dir = str(declare(
            self, 'output_dir', 'bags', 'folder that receives the bag folder', read_only=True))
        storage = str(declare(
            self, 'storage', 'mcap', 'rosbag2 storage plugin', read_only=True,
            choices=tuple(bagfile.STORAGES)))
        name = str(declare(
            self, 'bag_name', '', "bag folder name; '' = <UTC time>_<law>_<scenario>",
            read_only=True))
        topics = [str(t) for t in declare(
            self, 'topics', list(TOPIC_TYPES),
            'topics to record (names as in the node graph)', read_only=True)]
        law = str(declare(self, 'run.law', '', 'control law of the run',
                          read_only=True))
        scenario = str(declare(self, 'run.scenario', '', 'scenario of the run',
                               read_only=True))
        seed = int(declare(self, 'run.seed', 0, 'random seed of the run',
                           read_only=True, low=0))
        gains = str(declare(self, 'run.gains_json', '',
                            'controller gains of the run, as JSON text',
                            read_only=True))
        replaced = str(declare(
            self, 'run.replaced', '', "nodes of the graph a user's own nodes replace in "
            "this run, comma-separated ('': none)", read_only=True))
        flush_s = float(declare(
            self, 'flush_period_s', 0.1,
            'crash safety: longest span of receive stamps [s] (sim time with use_sim_time) '
            'kept in memory; a killed recorder loses no more (engraver bag repair reads '
            'the rest); also flushed every flush_period_s of wall time',
            read_only=True, low=0.001, high=10.0))
        rate_hz, mode = declare_rate_and_mode(self)
        #: receive stamps in sim time: read from the recorded /clock through a stamp gate
        #: (not rclpy's sim clock, which a stray /clock publisher would move: a far-future
        #: stamp once put every later message at 1000 s and broke the bag's order)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        if self._sim_time:
            # so rclpy's own /clock reader (its TimeSource's, which only this node clock
            # needs, and nothing here reads the node clock) goes: it took a second copy
            # of every /clock, one more delivery per step
            self._time_source.ros_time_is_active = False
        self._clock_gate = StampGate('/clock', rate_hz,
                                     declare_stamp_window(self))
        self._sim_now = 0

        topics = list(dict.fromkeys(topics))
        if not topics:
            raise ValueError('parameter topics: must name at least one topic')
        unknown = [t for t in topics if t not in TOPIC_TYPES]
        if unknown:
            raise ValueError(f'parameter topics: unknown topic {", ".join(unknown)} '
                             f'(known: {", ".join(TOPIC_TYPES)})')
        if gains:
            try:
                json.loads(gains)
            except json.JSONDecodeError as err:
                raise ValueError(f'parameter run.gains_json: not JSON ({err})') from err
        started = datetime.now(UTC)
        if not name:
            name = bagfile.bag_name(law, scenario, started)
        elif name in ('.', '..') or '/' in name or '\\' in name:
            raise ValueError(f'parameter bag_name: must be one folder name, got {name!r}')
        classes = {t: message_type(TOPIC_TYPES[t]) for t in topics}
        wrong = [n for n in replaced.split(',') if n and n not in REPLACEABLE]
        if wrong:
            raise ValueError(f'parameter run.replaced: {", ".join(wrong)} cannot be replaced '
                             f'(replaceable: {", ".join(REPLACEABLE)})')

        self.bag_path = Path(output_dir) / name
        self._types: dict[str, str] = {}
        self._offered: dict[str, list[Qos]] = {}
        self._closed = True  # nothing to finalize until the bag is open
        self._data_received = 0  # messages of the data topics (drain's quiet test)
        self._received_at_stop: int | None = None  # _data_received at the stop signal
        self._subscriptions_by_topic: dict[str, Subscription] = {}
        self._classes = classes
        self._resolved = {t: self.resolve_topic_name(t) for t in topics}
        #: data topics whose first publishers have not been seen yet: once they are, a
        #: topic whose publishers offer less than its reader asks (a user's node with
        #: rclpy's default QoS) is read anew with what they offer, unless something came
        #: already. Every reader exists from the start: a reader that matches a writer
        #: only after it has published depends on the writer's history, which Fast DDS
        #: does not always deliver to late joiners (eProsima/Fast-DDS#3822).
        self._undiscovered = [t for t in topics if t not in SYSTEM_TOPICS]
        #: readers replaced by an adapted one, and each topic's current reader's index
        self._retired: list[Subscription] = []
        self._current: dict[str, int] = {}
        for topic in topics:
            self._types[topic] = TOPIC_TYPES[topic]
            self._subscribe(topic, topic_qos(topic))

        argv = list(sys.argv if process_args is None else process_args)
        argv += list(kwargs.get('cli_args') or [])
        #: the run.* parameters given (never their defaults), and the recorder's own rate
        #: and mode: the values the plant and the controller report win over them
        self._run_params = {key: value for key, value in (
            ('law', law), ('scenario', scenario), ('seed', str(seed)), ('gains', gains),
            ('replaced', replaced))
            if f'run.{"gains_json" if key == "gains" else key}' in self._parameter_overrides}
        self._run_params.update({'rate_hz': repr(rate_hz), 'mode': mode})
        custom = {
            'engraver_ros.version': engraver_ros.__version__,
            **self._run_params,
            'params_files': ','.join(params_files(argv)),
            'started_utc': started.strftime('%Y-%m-%dT%H:%M:%S.%fZ'),
            'ros_domain_id': str(self.context.get_domain_id()),
        }
        #: first report of each REPORTING_NODES node of this namespace: its values
        self._reports: dict[str, dict[str, str]] = {}
        self._program_seen = False
        prefix = self.get_namespace().rstrip('/')
        self._report_names = {f'engraver_ros: {prefix}/{node}': node
                              for node in REPORTING_NODES}
        self.writer = bagfile.BagWriter(self.bag_path, storage, custom,
                                        flush_period_ns=round(flush_s * NS_PER_S))
        self._closed = False
        # a quiet graph (end of a run, sim time stopped) still gets its tail flushed
        self._flush_timer = self.create_timer(flush_s, self._flush_pending,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))

        self.diagnostics = Diagnostics(self)
        self._discovery_timer = self.create_timer(
            DISCOVERY_PERIOD_S, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._discover()
        self.diagnostics.values['bag'] = str(self.bag_path)
        self.diagnostics.values['storage'] = storage
        for topic in self._resolved.values():
            self.diagnostics.counters[f'messages {topic}'] = 0
        # set() logs the message: that is the start-up line naming the bag
        self.diagnostics.set('OK', f'recording {len(topics)} topics to {self.bag_path} '
                             f'({storage})')
        self.get_logger().debug(
            f'recording {", ".join(self._resolved.values())}')

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic as stored (absolute names)."""
        return self.writer.counts

    def _on_message(self, topic: str, raw: bytes) -> None:
        """Write one message's bytes, stamped with the node clock."""
        if self._closed:
            return
        if topic not in SYSTEM_TOPICS:
            self._data_received += 1
        elif topic == '/diagnostics' and len(self._reports) < len(REPORTING_NODES):
            self._on_diagnostics(raw)
        if topic == 'nc/status' and not self._program_seen:
            self._on_program(raw)
        if self._sim_time:
            if topic == '/clock':
                self._on_clock(raw)
            stamp = self._sim_now
        else:
            stamp = time.time_ns()
        name = self._resolved[topic]
        if name not in self._offered:
            self._offered[name] = self._publisher_qos(name)
        try:
            self.writer.write(name, self._types[topic], stamp, raw, self._offered[name])
        except bagfile.BagError as err:
            self.diagnostics.set('ERROR', str(err))
            self.diagnostics.count('write_errors')
            return
        self.diagnostics.count(f'messages {name}')
        self.diagnostics.stamp = stamp

    def _on_program(self, raw: bytes) -> None:
        """The first nc/status names the program: its file, digest and (read from the
        file, when its digest matches) its text go into the bag's custom_data."""
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.serialization import deserialize_message

        try:
            msg = deserialize_message(raw, DiagnosticArray)
            status = msg.status[0]
            values = {kv.key: kv.value for kv in status.values}
            file, digest = status.hardware_id, values['sha256']
            offset = values['work_offset_m']
        except (IndexError, KeyError, RuntimeError, ValueError) as err:
            self.diagnostics.receiving = ('nc/status', None)  # a refusal names the topic
            self.diagnostics.drop('nc/status', BadMessage(f'nc/status: {err}',
                                                          'undecodable'))
            return
        self._program_seen = True
        custom = {'program': file, 'program_sha256': digest, 'work_offset_m': offset}
        try:
            text = Path(file).read_text(encoding='utf-8')
        except (OSError, UnicodeDecodeError) as err:
            custom['program_text_missing'] = f'cannot read {file}: {err}'
        else:
            if hashlib.sha256(text.encode('utf-8')).hexdigest() == digest:
                custom['program_text'] = text
            else:
                custom['program_text_missing'] = (f'{file} has changed since the run '
                                                  'planned it (sha256 differs)')
        if 'program_text_missing' in custom:
            self.diagnostics.set('WARN', f'program text not recorded: '
                                 f'{custom["program_text_missing"]}')
        try:
            for key, value in custom.items():
                self.writer.set_custom_data(key, value)
            self.writer.write_provisional()
        except bagfile.BagError as err:
            self.diagnostics.set('ERROR', str(err))
            self.diagnostics.count('write_errors')

    def _on_clock(self, raw: bytes) -> None:
        """Advance the recorder's sim time to a /clock the gate accepts (others counted)."""
        try:
            if len(raw) < 12:
                raise BadMessage(f'/clock: {len(raw)} bytes', 'undecodable')
            sec, nanosec = struct.unpack_from('<iI' if raw[1] == 1 else '>iI', raw, 4)
            stamp = sec * NS_PER_S + nanosec
            self._clock_gate.check(stamp)
        except BadMessage as err:
            self.diagnostics.receiving = ('/clock', None)  # a refusal names the topic
            self.diagnostics.drop('clock', err)
            return
        self._clock_gate.accept(stamp)
        self._sim_now = stamp

    def _on_diagnostics(self, raw: bytes) -> None:
        """Keep the first report of the plant and the controller of what they run."""
        try:
            msg: Any = graph_typestore().deserialize_cdr(
                raw, 'diagnostic_msgs/msg/DiagnosticArray')
        except Exception as err:  # rosbags raises several types on bad bytes
            self.diagnostics.receiving = ('/diagnostics', None)  # a refusal names the topic
            self.diagnostics.drop('diagnostics', BadMessage(
                f'/diagnostics: {err}', 'undecodable'))
            return
        new = False
        for status in msg.status:
            node = self._report_names.get(status.name)
            if node is None or node in self._reports or status.hardware_id != node:
                continue
            values = {kv.key: kv.value for kv in status.values}
            if REPORTING_NODES[node] in values:
                self._reports[node] = values
                new = True
        if new:
            self._write_reports(final=False)

    def reported_custom_data(self, final: bool = True) -> dict[str, str]:
        """The custom_data keys from the nodes' reports (:func:`.custom_data.custom_data_of`)."""
        return custom_data_of(self._reports, self._run_params, final)

    def _write_reports(self, final: bool) -> None:
        """Set the reported custom_data; before close, also into the provisional
        metadata.yaml (a killed recorder's bag is repaired with them)."""
        custom = self.reported_custom_data(final)
        try:
            for key, value in custom.items():
                self.writer.set_custom_data(key, value)
            if not final:
                self.writer.write_provisional()
        except bagfile.BagError as err:
            self.diagnostics.set('ERROR', str(err))
            self.diagnostics.count('write_errors')
            return
        if final:
            notes = [f'{what}: {custom[key]}' for key, what in (
                ('run_parameters_disagree', "the nodes' values differ from the run "
                 'parameters (the nodes\' kept)'),
                ('missing_reports', 'no report of what they ran from'))
                if key in custom]
            if notes:
                self._log('WARN', f'bag {self.bag_path}: ' + '; '.join(notes))

    def _log(self, level: str, text: str) -> None:
        """Log ``text``, also after a shutdown (when /rosout's publisher is gone)."""
        if self.context.ok():
            log = self.get_logger()
            if level == 'WARN':
                log.warning(text)
            else:
                log.info(text)
        else:
            print(f'[{level}] [{self.get_name()}]: {text}', file=sys.stderr)

    def _flush_pending(self) -> None:
        """Put what was written since the last flush into the file (wall-clock timer)."""
        if self._closed or not self.writer.pending:
            return
        try:
            self.writer.flush()
        except bagfile.BagError as err:
            self.diagnostics.set('ERROR', str(err))
            self.diagnostics.count('flush_errors')

    def on_stop_signal(self) -> None:
        """Note how many data messages were in at the stop signal (run_node's hook)."""
        self._received_at_stop = self._data_received

    def drain(self, spin: Callable[[float], None], quiet_s: float = DRAIN_QUIET_S,
              limit_s: float = DRAIN_LIMIT_S) -> int:
        """Read on until the data topics are quiet, after a stop signal (run_node).

        What the publishers sent before they stopped is in this process's queues (up to
        a topic's depth): it is written, so the bag holds every state and command the
        plant published. Quiet: no data message for ``quiet_s`` of wall time, or for
        DRAIN_LIVE_QUIET_S while a data topic still has a publisher, which may resend (the
        system topics, /diagnostics among them, do not count: they go on while nodes live).

        Args:
            spin: Serves the executor for up to the given time [s].
            quiet_s: Quiet time that ends the drain [s].
            limit_s: Longest drain [s]; past it the recorder closes and says so.

        Returns:
            Data messages written while draining.
        """
        start = time.monotonic()
        first = last = self._data_received
        quiet_since = start
        data_topics = [name for topic, name in self._resolved.items()
                       if topic not in SYSTEM_TOPICS]
        while True:
            spin(DRAIN_SPIN_S)
            now = time.monotonic()
            if self._data_received != last:
                last, quiet_since = self._data_received, now
            elif now - quiet_since >= quiet_s and (
                    now - quiet_since >= DRAIN_LIVE_QUIET_S
                    or not has_publisher(self, data_topics)):
                break
            if now - start >= limit_s:
                self.get_logger().warning(
                    f'still receiving after {limit_s:g} s of draining: closing the bag')
                break
        drained = self._data_received - first
        after = self._data_received - (first if self._received_at_stop is None
                                       else self._received_at_stop)
        self.get_logger().info(f'drained {drained} messages in {time.monotonic() - start:.2f} '
                               f's; {after} data messages came in after the stop signal')
        return drained

    def _subscribe(self, topic: str, qos: QoSProfile | int) -> None:
        """Read ``topic`` with ``qos``; a reader it had before is retired: it stays (an
        rclpy subscription with event handlers cannot be destroyed safely while the
        executor may hold one of its events) but what it takes is ignored."""
        old = self._subscriptions_by_topic.get(topic)
        if old is not None:
            self._retired.append(old)

        index = self._current[topic] = len(self._retired)

        def take(raw: bytes) -> None:
            if self._current[topic] == index:
                self._on_message(topic, raw)

        self._subscriptions_by_topic[topic] = self.create_subscription(
            self._classes[topic], topic, take, qos, raw=True,
            # a mismatch with the first publishers is adapted to (_discover), a retired
            # reader's never reported
            event_callbacks=qos_events(
                self, topic, pending=lambda: topic in self._undiscovered
                or self._current[topic] != index))

    def _discover(self) -> None:
        """Read anew, with what they offer, each topic whose first publishers offer less
        than its reader asks."""
        for topic in list(self._undiscovered):
            try:
                infos = self.get_publishers_info_by_topic(self._resolved[topic])
            except Exception:  # graph queries fail once the context is shut down
                return
            if not infos:
                continue
            self._undiscovered.remove(topic)
            base = topic_qos(topic)
            assert isinstance(base, QoSProfile)
            qos = adapted_qos(base, [info.qos_profile for info in infos])
            if (qos.durability, qos.reliability) == (base.durability, base.reliability) \
                    or self.writer.counts.get(self._resolved[topic], 0):
                continue  # as asked; or it matched a writer already: a mismatch is reported
            self._subscribe(topic, qos)
            self.diagnostics.count('qos_adapted')
            self.diagnostics.values[f'qos {self._resolved[topic]}'] = (
                f'{qos.reliability.name.lower()} {qos.durability.name.lower()}')
            self.get_logger().info(
                f'{self._resolved[topic]}: reading {qos.reliability.name.lower()} '
                f'{qos.durability.name.lower()}, as its publishers offer')
        if not self._undiscovered:
            self._discovery_timer.cancel()

    def _publisher_qos(self, topic: str) -> list[Qos]:
        """The QoS offered by the publishers of ``topic`` now (recorded as rosbag2 does)."""
        try:
            infos: list[TopicEndpointInfo] = self.get_publishers_info_by_topic(topic)
            return [to_bag_qos(info.qos_profile) for info in infos]
        except Exception:  # graph queries fail once the context is shut down
            return []

    def close(self) -> None:
        """Stop recording and finalize the bag (metadata.yaml); later calls do nothing."""
        if self._closed:
            return
        self._closed = True
        self._flush_timer.cancel()
        self._write_reports(final=True)
        self.writer.close()
        text = f'bag {self.bag_path}: closed, {sum(self.writer.counts.values())} messages'
        errors = {k: v for k, v in self.diagnostics.counters.items()
                  if k in ('write_errors', 'flush_errors') and v}
        if errors:
            text += ' (NOT written: ' + ', '.join(f'{v} {k}' for k, v in errors.items()) + ')'
        self._log('INFO', text)

    def destroy_node(self) -> None:
        """Finalize the bag, then destroy the node."""
        self.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the node (``ros2 run engraver_ros bag_recorder``).

    run_node spins rclpy's EventsExecutor; on SIGINT or SIGTERM it calls drain() (read
    on until the data topics are quiet), then close() finalizes the bag (metadata.yaml).
    """
    return run_node(partial(BagRecorder, process_args=args), args)


if __name__ == '__main__':
    sys.exit(main())
