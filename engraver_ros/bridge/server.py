"""The bridge's WebSocket server (Foxglove SDK): channels of the graph's topics, sim time,
parameters and client publishing, handed to the graph's side as tasks (no rclpy).

The SDK calls the listener on its own threads. Nothing there touches ROS: a request is
queued as a task that the node runs on its executor's thread (:meth:`BridgeServer.serve`),
and a parameter request waits for its answer, at most ``request_timeout_s``. What is
forwarded goes by :meth:`BridgeServer.forward`, which never blocks: the SDK queues it per
client (``backlog`` messages; a full queue drops that client's oldest data message).
"""

from __future__ import annotations

import queue
import struct
import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Protocol

import foxglove
from foxglove import Capability, Schema, StatusLevel
from foxglove.websocket import ChannelView, Client, ClientChannel, ServerListener

from .clients import ClientTopics, SdkEvents
from .schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, decode, ros2msg_schema

__all__ = ['PROTOCOL', 'BridgeServer', 'Graph', 'ParameterAnswer', 'clock_stamp_ns']

#: The WebSocket subprotocol the SDK speaks (foxglove.websocket.v1's successor: the same
#: operations and binary opcodes under the SDK's name).
PROTOCOL = 'foxglove.sdk.v1'

#: What the graph's side answers a parameter request with: the parameters (their values
#: now) and the errors, one line each (an unknown name, a node's refusal and its reason).
ParameterAnswer = tuple[list[foxglove.Parameter], list[str]]


class Graph(Protocol):
    """What the bridge asks of the graph's side, always on the node's thread."""

    def subscribe(self, topic: str) -> None:
        """Start reading ``topic`` (its first client subscribed)."""

    def unsubscribe(self, topic: str) -> None:
        """Stop reading ``topic`` (its last client left)."""

    def fetch_parameters(self, names: list[str], done: Future[ParameterAnswer]) -> None:
        """Answer ``done`` with the parameters ``names`` (all of every node if empty)."""

    def apply_parameters(self, params: list[foxglove.Parameter],
                       done: Future[ParameterAnswer]) -> None:
        """Set ``params`` through their nodes; answer ``done`` with their values then."""

    def advertise_client(self, topic: str, msgtype: str) -> None:
        """Make ready to publish on ``topic`` (a client advertised it)."""

    def publish(self, topic: str, raw: bytes) -> None:
        """Publish a client's message (CDR bytes, checked) on ``topic``."""


def clock_stamp_ns(raw: bytes) -> int:
    """The time [ns] of a rosgraph_msgs/Clock's CDR bytes.

    Raises:
        ValueError: the bytes are too short for a Clock.
    """
    if len(raw) < 12:
        raise ValueError(f'/clock: {len(raw)} bytes, a Clock has 12')
    sec, nanosec = struct.unpack_from('<iI' if raw[1] == 1 else '>iI', raw, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


class BridgeServer:
    """The Foxglove WebSocket server of the graph.

    Attributes:
        events: the SDK's own reports (clients, full send buffers), counted.
        refusals: (counter, explanation) of every request refused, for the node to count
            and report; each also went to the clients as an error status.
    """

    def __init__(self, *, host: str, port: int, backlog: int, client_topics: ClientTopics,
                 request_timeout_s: float, name: str = 'engraver_ros',
                 wake: Callable[[], None] | None = None) -> None:
        """Start listening on ``host``:``port`` (0: a free port). ``wake`` (thread-safe) is
        called whenever a task is queued or a refusal kept, so that the node serves them
        at once instead of polling.

        Raises:
            ValueError: the address cannot be listened on (the SDK's reason).
        """
        self.events = SdkEvents()
        self.events.install()
        self.client_topics = client_topics
        self.request_timeout_s = request_timeout_s
        self.refusals: deque[tuple[str, str]] = deque(maxlen=1000)
        self._tasks: queue.SimpleQueue[Callable[[Graph], None]] = queue.SimpleQueue()
        self._wake = wake
        self._channels: dict[str, foxglove.Channel] = {}
        self._lock = threading.Lock()
        self._subscribers: dict[str, set[int]] = {}
        self._client_channels: dict[tuple[int, int], str] = {}
        self.counts = {'client_messages': 0, 'parameter_requests': 0}
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port,
                capabilities=[Capability.ClientPublish, Capability.Parameters,
                              Capability.Time],
                server_listener=_Listener(self), supported_encodings=[MESSAGE_ENCODING],
                message_backlog_size=backlog)
        except Exception as err:  # the SDK raises its own error type for a busy port
            raise ValueError(f'cannot listen on {host}:{port}: {err}') from err
        self.host = host

    @property
    def port(self) -> int:
        """The port listened on."""
        port: int = self.server.port
        return port

    @property
    def url(self) -> str:
        """The address a Foxglove app connects to."""
        return f'ws://{self.host}:{self.port}'

    # -- the graph's side (the node's thread) ---------------------------------------------

    def advertise(self, topic: str, msgtype: str) -> None:
        """Offer ``topic`` (a resolved ROS name) to the clients, with its schema.

        Raises:
            UnknownTypeError: no definition of ``msgtype``.
        """
        if topic in self._channels:
            return
        schema = Schema(name=msgtype, encoding=SCHEMA_ENCODING, data=ros2msg_schema(msgtype))
        self._channels[topic] = foxglove.Channel(topic, schema=schema,
                                                 message_encoding=MESSAGE_ENCODING)

    def unadvertise(self, topic: str) -> None:
        """Withdraw ``topic`` (no publisher left)."""
        channel = self._channels.pop(topic, None)
        if channel is not None:
            channel.close()

    @property
    def topics(self) -> list[str]:
        """The topics advertised now."""
        return list(self._channels)

    def subscribed(self, topic: str) -> bool:
        """Whether a client reads ``topic`` now."""
        with self._lock:
            return bool(self._subscribers.get(topic))

    def forward(self, topic: str, raw: bytes, log_time_ns: int) -> None:
        """Send one message's bytes, as received, to the clients that read ``topic``."""
        channel = self._channels.get(topic)
        if channel is not None:
            channel.log(raw, log_time=log_time_ns)

    def broadcast_time(self, stamp_ns: int) -> None:
        """Set the clients' clock to ``stamp_ns`` [ns] (sim time)."""
        self.server.broadcast_time(stamp_ns)

    def publish_parameters(self, params: list[foxglove.Parameter]) -> None:
        """Send changed values to the clients subscribed to them."""
        if params:
            self.server.publish_parameter_values(params)

    def serve(self, graph: Graph, limit: int = 100) -> int:
        """Run up to ``limit`` queued tasks on the node's thread; return how many ran."""
        ran = 0
        while ran < limit:
            try:
                task = self._tasks.get_nowait()
            except queue.Empty:
                break
            task(graph)
            ran += 1
        return ran

    def refuse(self, counter: str, text: str) -> None:
        """Tell every client why a request is refused (status error) and keep it for the
        node's count."""
        self.refusals.append((counter, text))
        self.server.publish_status(text, StatusLevel.Error)
        if self._wake is not None:
            self._wake()

    def stop(self) -> None:
        """Close every channel and stop listening."""
        for topic in list(self._channels):
            self.unadvertise(topic)
        self.server.stop()
        self.events.uninstall()

    # -- the listener's side (the SDK's threads) ------------------------------------------

    def _queue(self, task: Callable[[Graph], None]) -> None:
        self._tasks.put(task)
        if self._wake is not None:
            self._wake()

    def _on_subscribe(self, client: int, topic: str) -> None:
        with self._lock:
            readers = self._subscribers.setdefault(topic, set())
            first = not readers
            readers.add(client)
        if first:
            self._queue(lambda graph: graph.subscribe(topic))

    def _on_unsubscribe(self, client: int, topic: str) -> None:
        with self._lock:
            readers = self._subscribers.get(topic, set())
            readers.discard(client)
            last = not readers
        if last:
            self._queue(lambda graph: graph.unsubscribe(topic))

    def _parameters(self, ask: Callable[[Graph, Future[ParameterAnswer]], None],
                    what: str) -> list[foxglove.Parameter]:
        """Queue a parameter request, wait for its answer; its errors go to the clients."""
        self.counts['parameter_requests'] += 1
        done: Future[ParameterAnswer] = Future()
        self._queue(lambda graph: ask(graph, done))
        try:
            params, errors = done.result(timeout=self.request_timeout_s)
        except FutureTimeout:
            self.refuse('parameter_timeout', f'{what}: no answer from the nodes within '
                        f'{self.request_timeout_s:g} s (request_timeout_s)')
            return []
        except Exception as err:  # the graph's side failed: said, never swallowed
            self.refuse('parameter_error', f'{what}: {type(err).__name__}: {err}')
            return []
        for text in errors:
            self.refuse('parameter', text)
        return params

    def _on_client_advertise(self, client: int, channel: ClientChannel) -> None:
        topic = channel.topic if channel.topic.startswith('/') else f'/{channel.topic}'
        reason = self.client_topics.refusal(topic, channel.encoding, channel.schema_name)
        if reason is not None:
            self.refuse('client_advertise', reason)
            return
        with self._lock:
            self._client_channels[(client, channel.id)] = topic
        msgtype = self.client_topics.types[topic]
        self._queue(lambda graph: graph.advertise_client(topic, msgtype))

    def _on_message_data(self, client: int, channel_id: int, data: bytes) -> None:
        with self._lock:
            topic = self._client_channels.get((client, channel_id))
        if topic is None:
            self.refuse('client_publish', f'a message of client {client} on channel '
                        f'{channel_id} refused: that channel was not accepted (refused at '
                        'its advertisement, or never advertised)')
            return
        raw = bytes(data)
        try:
            decode(raw, self.client_topics.types[topic])
        except ValueError as err:
            self.refuse('client_publish', f'a message on {topic} refused: {err}')
            return
        self.counts['client_messages'] += 1
        self._queue(lambda graph: graph.publish(topic, raw))


class _Listener(ServerListener):
    """The SDK's callbacks, passed to the server (its threads)."""

    def __init__(self, server: BridgeServer) -> None:
        self.server = server

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.server._on_subscribe(client.id, channel.topic)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.server._on_unsubscribe(client.id, channel.topic)

    def on_get_parameters(self, client: Client, param_names: list[str],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        names = list(param_names)
        return self.server._parameters(lambda graph, done: graph.fetch_parameters(names, done),
                                       f'get parameters {", ".join(names) or "(all)"}')

    def on_set_parameters(self, client: Client, parameters: list[foxglove.Parameter],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        params = list(parameters)
        return self.server._parameters(
            lambda graph, done: graph.apply_parameters(params, done),
            f'set parameters {", ".join(p.name for p in params)}')

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self.server._on_client_advertise(client.id, channel)

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        with self.server._lock:
            self.server._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        self.server._on_message_data(client.id, client_channel_id, data)


