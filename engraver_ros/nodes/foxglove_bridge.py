"""foxglove_bridge: the running graph, live in the Foxglove app, over its WebSocket protocol.

Serves every topic of the graph that has a publisher (advertised as it appears, withdrawn
when its last publisher goes) with its ROS 2 schema (ros2msg), the messages as received
(CDR, not re-encoded), read only while a client subscribes; the clients' clock follows
/clock (sim time). The app's parameters panel gets, sets and follows every node's
parameters (``/<node>.<parameter>``), each set checked by the node itself; a refusal goes
to the app as an error status with the node's reason. Clients may publish on the topics
of ``client_topics`` only (default ``disturbance/wrench``: a push at the tool tip).

Off the lockstep's critical path: no node waits for it; it reads as any recorder does, a
slow or stuck client loses messages for itself (``message_backlog_size`` per client).

Subscribes:
    every graph topic a client subscribes to (raw CDR), /clock (the clients' time),
    /parameter_events (the values the app follows).

Publishes:
    the ``client_topics`` a client advertised (rclpy's default QoS: reliable, volatile,
    depth 10, as a hand publish), /diagnostics (clients, channels, refusals, the SDK's
    full send buffers).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any, cast

from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from ..bridge import (
    DEFAULT_BACKLOG,
    DEFAULT_CLIENT_TOPICS,
    LOCAL_HOST,
    BridgeServer,
    ClientTopics,
    ParameterAnswer,
    UnknownTypeError,
    clock_stamp_ns,
    host_warning,
)
from ..bridge import parameters as fxp
from ..contract import BadMessage
from .diagnostics import Diagnostics
from .parameters import declare
from .qos import PUSH_QOS
from .readers import readers_matched
from .runner import WithHooks, run_node
from .topics import TOPIC_TYPES, message_type

__all__ = ['HISTORY_DEPTH', 'FoxgloveBridge', 'main']

#: Topics a client that subscribes late needs the history of, and how much: the
#: machine's latest pose; every tile of the workpiece (each array holds the tiles cut
#: since the one before). Others are read from the subscription on (volatile).
HISTORY_DEPTH = {'machine/markers': 1, 'workpiece/markers': 10000}

#: Wall time between two looks at what waits without a request to wake the node (client
#: messages whose readers have not matched yet, the SDK's log lines) [s]; the clients'
#: requests wake it at once.
SERVE_PERIOD_S = 0.1


class FoxgloveBridge(Node, WithHooks):
    """The Foxglove WebSocket server of the graph (:class:`engraver_ros.bridge.BridgeServer`)."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, start listening, read /clock and /parameter_events.

        Raises:
            ValueError: a client topic is not the graph's, or the port cannot be listened on.
            rclpy.exceptions.ParameterException: a parameter's type or value is invalid.
        """
        super().__init__('foxglove_bridge', **kwargs)
        host = str(declare(self, 'host', LOCAL_HOST,
                           f'address listened on ({LOCAL_HOST}: this machine only; another '
                           'is an explicit choice, warned of)', read_only=True))
        port = int(declare(self, 'port', 8765, 'TCP port listened on (0: any free one)',
                           read_only=True, low=0, high=65535))
        topics = [str(t) for t in declare(
            self, 'client_topics', list(DEFAULT_CLIENT_TOPICS),
            'topics a client may publish on (graph names)', read_only=True)]
        backlog = int(declare(
            self, 'message_backlog_size', DEFAULT_BACKLOG, 'messages buffered per client; '
            'when full, that client\'s oldest data message is dropped (for it alone)',
            read_only=True, low=1, high=1_000_000))
        timeout_s = float(declare(self, 'request_timeout_s', 5.0, 'longest wait for the '
                                  "nodes' answer to a parameter request [s] (wall)",
                                  read_only=True, low=0.01, high=600.0))
        discovery_s = float(declare(self, 'discovery_period_s', 0.5, 'how often topics that '
                                    'appeared or went are looked for [s] (wall)',
                                    read_only=True, low=0.01, high=60.0))
        self.publish_wait_s = float(declare(
            self, 'publish_wait_s', 5.0, "longest wait for a client topic's readers to "
            'match before its first message is refused [s] (wall)', read_only=True,
            low=0.01, high=600.0))
        warning = host_warning(host)
        if warning is not None:
            print(f'WARNING: {warning}', file=sys.stderr)
            self.get_logger().warning(warning)
        resolved = {t: self.resolve_topic_name(t) for t in TOPIC_TYPES}
        allowed = ClientTopics.of(topics, resolved, TOPIC_TYPES)
        self._wake = self.create_guard_condition(self._serve)
        self.server = BridgeServer(host=host, port=port, backlog=backlog,
                                   client_topics=allowed, request_timeout_s=timeout_s,
                                   wake=self._wake.trigger)
        self._graph_names = {name: topic for topic, name in resolved.items()}
        self._reads: dict[str, Subscription] = {}
        self._writers: dict[str, Publisher] = {}
        self._pending: list[tuple[Publisher, bytes, float]] = []
        self._param_clients: dict[str, AsyncParameterClient] = {}
        self._unknown_types: set[str] = set()
        self._sim_now = 0
        self.diagnostics = Diagnostics(self, refresh=self._refresh)
        self.diagnostics.values['url'] = self.server.url
        for key in ('clients_joined', 'clients_left', 'outbox_full_events', 'forwarded'):
            self.diagnostics.count(key, 0)

        self.create_subscription(message_type('rosgraph_msgs/msg/Clock'), '/clock',
                                 self._on_clock, QoSProfile(depth=1000), raw=True)
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_parameter_event,
                                 QoSProfile(depth=1000))

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(discovery_s, self._discover, clock=steady)
        self.create_timer(SERVE_PERIOD_S, self._serve, clock=steady)
        self._discover()
        self.diagnostics.set('OK', f'serving the graph to Foxglove on {self.server.url}')

    # -- topics -----------------------------------------------------------------------------

    def _discover(self) -> None:
        """Advertise the topics that have publishers, withdraw those that have none."""
        try:
            found = dict(self.get_topic_names_and_types())
        except Exception:  # graph queries fail once the context is shut down
            return
        live = {name: types for name, types in found.items()
                if self.count_publishers(name) > len(self._own_writers(name))}
        for name in set(self.server.topics) - set(live):
            self.server.unadvertise(name)
        for name, types in live.items():
            if name in self.server.topics or name in self._unknown_types:
                continue
            try:
                if len(types) != 1:
                    raise UnknownTypeError(f'{len(types)} types ({", ".join(types)})')
                self.server.advertise(name, types[0])
            except UnknownTypeError as err:
                self._unknown_types.add(name)
                self.diagnostics.count('unadvertised_topics')
                self.get_logger().warning(f'{name} not offered to Foxglove: {err}')

    def _own_writers(self, name: str) -> list[Publisher]:
        return [w for w in self._writers.values() if w.topic_name == name]

    def subscribe(self, topic: str) -> None:
        """Read ``topic`` raw and forward it (its first client subscribed), with the QoS its
        publishers offer: reliable unless one is best effort; transient local with its
        history for the topics of HISTORY_DEPTH whose every publisher keeps one."""
        if topic in self._reads or topic == '/clock':
            return
        try:
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            types = dict(self.get_topic_names_and_types()).get(topic, [])
            kind = message_type(types[0])
        except (IndexError, ValueError) as err:
            self.diagnostics.count('unreadable_topics')
            self.get_logger().warning(f'{topic}: cannot read it for Foxglove: {err}')
            return
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        depth = HISTORY_DEPTH.get(self._graph_names.get(topic, ''), 0)
        latched = depth > 0 and bool(offered) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        qos = QoSProfile(depth=depth if latched else 1000,
                         reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                         else DurabilityPolicy.VOLATILE)
        self._reads[topic] = self.create_subscription(
            kind, topic, lambda raw: self._forward(topic, cast(bytes, raw)), qos, raw=True)

    def unsubscribe(self, topic: str) -> None:
        """Stop reading ``topic`` (its last client left)."""
        reader = self._reads.pop(topic, None)
        if reader is not None:
            self.destroy_subscription(reader)

    def _forward(self, topic: str, raw: bytes) -> None:
        self.server.forward(topic, raw, self._sim_now)
        self.diagnostics.count('forwarded')

    def _on_clock(self, raw: bytes) -> None:
        """The clients' clock follows sim time; /clock itself is forwarded when read."""
        try:
            stamp = clock_stamp_ns(raw)
        except ValueError as err:
            self.diagnostics.receiving = ('/clock', None)
            self.diagnostics.drop('clock', BadMessage(str(err), 'undecodable'))
            return
        self._sim_now = stamp
        self.server.broadcast_time(stamp)
        if self.server.subscribed('/clock'):
            self._forward('/clock', raw)

    # -- parameters -------------------------------------------------------------------------

    def _client(self, node: str) -> AsyncParameterClient:
        """The parameter client of ``node`` (its services' client, made once)."""
        if node not in self._param_clients:
            self._param_clients[node] = AsyncParameterClient(self, node)
        return self._param_clients[node]

    def _nodes(self) -> list[str]:
        """The fully qualified names of the graph's nodes now."""
        return sorted(f'{ns.rstrip("/")}/{name}'
                      for name, ns in self.get_node_names_and_namespaces())

    def fetch_parameters(self, names: list[str], done: Future[ParameterAnswer]) -> None:
        """Answer ``done`` with the values of ``names`` (every node's all if empty)."""
        errors: list[str] = []
        wanted = self._by_node(names, errors) if names else dict.fromkeys(self._nodes())
        gather = _Gather(done, errors, len(wanted))
        for node, params in wanted.items():
            self._declared(node, params, gather,
                           lambda n, c, known: self._get(n, c, known, gather))

    def _declared(self, node: str, names: list[str] | None, gather: _Gather,
                  then: Callable[[str, AsyncParameterClient, list[str]], None]) -> None:
        """``then(node, client, names)`` with those of ``names`` (None: all) that ``node``
        declares; each other one is an error in ``gather``."""
        client = self._ready(node, gather)
        if client is None:
            return

        def listed(future: Any) -> None:
            declared = set(future.result().result.names)
            known = sorted(declared) if names is None else [n for n in names if n in declared]
            for name in sorted(set(names or ()) - declared):
                gather.errors.append(f'{fxp.join_name(node, name)}: {node} declares no such '
                                     'parameter')
            then(node, client, known)
        client.list_parameters().add_done_callback(gather.guard(node, listed))

    def _get(self, node: str, client: AsyncParameterClient, params: list[str],
             gather: _Gather) -> None:
        """Get ``params`` of ``node`` into ``gather``."""
        if not params:
            gather.add([])
            return

        def got(future: Any) -> None:
            values = future.result().values
            gather.add([fxp.to_foxglove(fxp.join_name(node, name), value)
                        for name, value in zip(params, values, strict=True)])
        client.get_parameters(params).add_done_callback(gather.guard(node, got))

    def apply_parameters(self, params: list[Any], done: Future[ParameterAnswer]) -> None:
        """Set ``params`` through each one's node (its own checks), then answer ``done``
        with their values; a refusal is an error with the node's reason."""
        errors: list[str] = []
        wanted = self._by_node([p.name for p in params], errors)
        by_name = {p.name: p for p in params}

        def with_types(node: str, client: AsyncParameterClient, known: list[str]) -> None:
            if not known:
                gather.add([])
                return
            client.get_parameters(known).add_done_callback(gather.guard(node, lambda f: self._set(
                node, client, [by_name[fxp.join_name(node, n)] for n in known],
                [v.type for v in f.result().values], gather)))

        gather = _Gather(done, errors, len(wanted))
        for node, names in wanted.items():
            self._declared(node, names, gather, with_types)

    def _set(self, node: str, client: AsyncParameterClient, params: list[Any],
             types: list[int], gather: _Gather) -> None:
        """Set ``params`` (their current ROS types ``types``) on ``node``, then get them."""
        names, ros = [], []
        for param, current in zip(params, types, strict=True):
            _, name = fxp.split_name(param.name)
            try:
                kind, value = fxp.ros_value(param, current)
            except ValueError as err:
                gather.errors.append(str(err))
                continue
            names.append(name)
            ros.append(Parameter(name, Parameter.Type(kind), value))
        if not ros:
            gather.add([])
            return

        def after(future: Any) -> None:
            for name, result in zip(names, future.result().results, strict=True):
                if not result.successful:
                    gather.errors.append(f'{fxp.join_name(node, name)}: refused by {node}: '
                                         f'{result.reason}')
            self._get(node, client, names, gather)
        client.set_parameters(ros).add_done_callback(gather.guard(node, after))

    def _by_node(self, names: Sequence[str], errors: list[str]) -> dict[str, list[str] | None]:
        """``names`` grouped by node; bad names and unknown nodes go to ``errors``."""
        nodes = set(self._nodes())
        out: dict[str, list[str] | None] = {}
        for full in names:
            try:
                node, name = fxp.split_name(full)
            except ValueError as err:
                errors.append(str(err))
                continue
            if node not in nodes:
                errors.append(f'{full}: no node {node} on the graph (nodes: '
                              f'{", ".join(sorted(nodes))})')
                continue
            listed = out.setdefault(node, [])
            assert listed is not None
            listed.append(name)
        return out

    def _ready(self, node: str, gather: _Gather) -> AsyncParameterClient | None:
        """``node``'s parameter client if its services are up, else an error in ``gather``."""
        client = self._client(node)
        if client.services_are_ready():
            return client
        gather.errors.append(f'{node}: its parameter services are not (yet) reachable')
        gather.add([])
        return None

    def _on_parameter_event(self, event: Any) -> None:
        """Send the new and changed values of every node to the clients following them."""
        params = [fxp.to_foxglove(fxp.join_name(event.node, p.name), p.value)
                  for p in (*event.new_parameters, *event.changed_parameters)]
        self.server.publish_parameters(params)

    # -- client publishing ------------------------------------------------------------------

    def advertise_client(self, topic: str, msgtype: str) -> None:
        """A writer for a client topic (kept for the bridge's life: a message still to be
        acknowledged is never cut off)."""
        if topic not in self._writers:
            self._writers[topic] = self.create_publisher(message_type(msgtype), topic,
                                                         PUSH_QOS)

    def publish(self, topic: str, raw: bytes) -> None:
        """Publish a client's message once the topic's readers have matched the writer."""
        self._pending.append((self._writers[topic], raw, time.monotonic() + self.publish_wait_s))
        self._flush()

    def _flush(self) -> None:
        """Publish the pending client messages whose readers are there; refuse those whose
        readers did not come within publish_wait_s."""
        keep = []
        for writer, raw, deadline in self._pending:
            if readers_matched(self, (writer,), at_least=1):
                writer.publish(raw)
                self.diagnostics.count('client_messages_published')
            elif time.monotonic() > deadline:
                self.server.refuse('client_publish', f'a message on {writer.topic_name} '
                                   f'refused: no reader matched within {self.publish_wait_s:g}'
                                   ' s (publish_wait_s)')
            else:
                keep.append((writer, raw, deadline))
        self._pending = keep

    # -- the loop ---------------------------------------------------------------------------

    def _serve(self) -> None:
        """Run the clients' queued requests; report refusals and the SDK's events."""
        self.server.serve(self)
        if self._pending:
            self._flush()
        while self.server.refusals:
            counter, text = self.server.refusals.popleft()
            if counter.startswith('client_'):  # a message refused, as every node's
                self.diagnostics.receiving = ('', None)
                self.diagnostics.drop(counter, BadMessage(text))
            else:  # an answer to the app's request, not a fault of the run
                self.diagnostics.count(f'{counter}_errors')
                self.get_logger().warning(text)
        for level, text in self.server.events.take():
            log = self.get_logger()
            if level == 'INFO':
                log.info(text)
            elif level == 'WARN':
                log.warning(text)
            else:
                log.error(text)

    def _refresh(self) -> None:
        """The clients, channels and the SDK's counts into the next /diagnostics."""
        values, counters = self.diagnostics.values, self.diagnostics.counters
        counters.update(self.server.events.counts)
        counters.update(self.server.counts)
        values['clients'] = str(len(self.server.events.clients))
        values['channels'] = str(len(self.server.topics))
        values['read_topics'] = ', '.join(sorted(self._reads))
        values['read_topics_unmatched'] = ', '.join(sorted(
            topic for topic, reader in self._reads.items()
            if reader.get_publisher_count() < max(1, self._publishers_of(topic))))

    def _publishers_of(self, topic: str) -> int:
        """How many publishers of ``topic`` the graph has, the bridge's own aside."""
        return self.count_publishers(topic) - len(self._own_writers(topic))

    def close(self) -> None:
        """Stop the server (run_node's hook, before destroy_node)."""
        self.server.stop()


class _Gather:
    """The answers of several nodes to one parameter request, into one future."""

    def __init__(self, done: Future[ParameterAnswer], errors: list[str], waiting: int) -> None:
        self.done, self.errors, self.waiting = done, errors, waiting
        self.params: list[Any] = []
        if waiting == 0:
            self._finish()

    def guard(self, node: str, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        """``callback`` of a service future; a failure is this node's error and answer."""
        def guarded(future: Any) -> None:
            try:
                callback(future)
            except Exception as err:  # a failed call or a malformed answer: said, not lost
                self.errors.append(f'{node}: parameter service failed: '
                                   f'{type(err).__name__}: {err}')
                self.add([])
        return guarded

    def add(self, params: list[Any]) -> None:
        """One node's answer."""
        self.params.extend(params)
        self.waiting -= 1
        if self.waiting <= 0:
            self._finish()

    def _finish(self) -> None:
        if not self.done.done():  # the request may have timed out on the server's side
            self.done.set_result((self.params, self.errors))


def main(args: Sequence[str] | None = None) -> int:
    """Run the node (``ros2 run engraver_ros foxglove_bridge``)."""
    make: Callable[[], Node] = FoxgloveBridge
    return run_node(make, args, events_executor=False)


if __name__ == '__main__':
    sys.exit(main())
